"""evaluate_model against direct metric calls, and the eval / predict / export commands end to end."""

import csv
import json

import cv2
import numpy as np
import pytest
import torch
from torch import nn

from plnet_plugin import cli, metrics
from plnet_plugin.evaluation import EvalProtocol, evaluate_model, write_evaluation
from plnet_plugin.evaluation.predict import read_ply_header, write_ply
from plnet_plugin.geometry import pixel_rays

NET_H, NET_W = 64, 96


class ConstantDepth(nn.Module):
    """A stand-in network predicting the same depth everywhere, at its own resolution."""

    def __init__(self, value=1.7):
        super().__init__()
        self.height, self.width = NET_H, NET_W
        self.value = nn.Parameter(torch.tensor(value))

    def forward(self, image, K):
        assert image.shape[-2:] == (NET_H, NET_W) and K.shape == (image.shape[0], 3, 3)
        depth = self.value.expand(image.shape[0], 1, NET_H, NET_W)
        return {0: {"depth": depth, "disp": 1 / depth}}


def plane_sample(height=120, width=160, tilt=0.3, seed=0):
    """A tilted-plane test sample: two planes (left/right halves), exact labels, a border-free eval mask."""
    K = torch.tensor([[150.0, 0, width / 2 - 0.5], [0, 150.0, height / 2 - 0.5], [0, 0, 1]])
    rays = pixel_rays(K[None], height, width)[0]
    depth = 3.0 / (1.0 + tilt * rays[0])  # plane z + tilt x = 3
    depth[:, width // 2 :] = 2.0  # a fronto-parallel plane on the right
    rng = np.random.default_rng(seed)
    color = torch.from_numpy(rng.uniform(0.2, 0.8, (3, height, width)).astype(np.float32))
    plane_gt = torch.ones(height, width, dtype=torch.int64)
    plane_gt[:, width // 2 :] = 2
    line_gt = torch.zeros(height, width, dtype=torch.int64)
    line_gt[height // 2, 10:-10] = 1  # a row across both planes: a bent line
    line_gt[10:-10, width // 4] = 2  # a column on the tilted plane: a straight line
    mask = torch.zeros(1, height, width, dtype=torch.bool)
    mask[:, 5:-5, 5:-5] = True
    return {"color": color, "K": K, "depth_gt": depth[None], "eval_mask": mask, "plane_gt": plane_gt,
            "line_gt": line_gt, "name": f"plane{seed}"}, rays


def test_evaluate_model_equals_direct_metric_calls():
    sample, rays = plane_sample()
    protocol = EvalProtocol("exact-only", structure_labels=("exact",))
    results = evaluate_model(ConstantDepth(), [sample, sample], protocol=protocol, progress=False, examples=1)
    pred = torch.full((120, 160), 1.7)
    direct = metrics.depth_metrics(pred, sample["depth_gt"][0], mask=sample["eval_mask"][0])
    for name in metrics.DEPTH_METRIC_NAMES:
        assert results["depth"][name] == pytest.approx(direct[name], rel=1e-6)
    assert results["depth"]["num_images"] == 2 and len(results["per_image"]) == 2
    for kind, key, labels in (("plane", "flatness", "plane_gt"), ("line", "straightness", "line_gt")):
        expected = metrics.structure_metrics(pred, sample["depth_gt"][0], rays, sample[labels], kind=kind,
                                             mask=sample["eval_mask"][0])
        got = results[key]["exact"]
        assert got["num_instances"] == 2 * expected["num_instances"]
        for name in ("avg_dev", "max_dev", "ratio", "gt_avg_dev"):
            assert got[name] == pytest.approx(expected[name], rel=1e-6, abs=1e-12)
    # the GT planes are exact and the straight column is exact, the row bends between the planes
    assert results["flatness"]["exact"]["gt_avg_dev"] < 1e-6
    example = results["examples"][0]
    assert example["pred"].shape == (120, 160) and np.isfinite(example["plane_dev_exact"]).any()


def test_clip_instances_scores_only_the_pixels_inside_the_eval_mask():
    sample, rays = plane_sample()
    sample["line_gt"][60, :] = 1   # the bent row now runs 5 px past the mask's border at each end
    whole = evaluate_model(ConstantDepth(), [sample], protocol=EvalProtocol("e", structure_labels=("exact",)),
                           progress=False)
    clipped = evaluate_model(ConstantDepth(), [sample], progress=False,
                             protocol=EvalProtocol("e", structure_labels=("exact",), clip_instances=True))
    assert clipped["clip_instances"] and not whole["clip_instances"]
    pred, mask = torch.full((120, 160), 1.7), sample["eval_mask"][0]
    for key, kind, labels in (("flatness", "plane", "plane_gt"), ("straightness", "line", "line_gt")):
        expected = metrics.structure_metrics(pred, sample["depth_gt"][0], rays, sample[labels], kind=kind, mask=mask,
                                             instance_mask=mask)
        for name in ("avg_dev", "max_dev", "ratio", "gt_avg_dev_all"):
            assert clipped[key]["exact"][name] == pytest.approx(expected[name], rel=1e-6, abs=1e-12)
    # clipping the bent row's ends changes its GT deviations
    bent = [whole["straightness"]["exact"]["gt_avg_dev_all"], clipped["straightness"]["exact"]["gt_avg_dev_all"]]
    assert bent[0] > 0 and bent[1] != pytest.approx(bent[0], rel=1e-3)


class RecordingDepth(ConstantDepth):
    """ConstantDepth that keeps the images it was given."""

    def forward(self, image, K):
        self.seen = image.clone()
        return super().forward(image, K)


def test_official_protocols_feed_the_network_a_lanczos_resized_8_bit_image():
    from PIL import Image

    from plnet_plugin.evaluation import PROTOCOLS, predict_depth

    assert PROTOCOLS["nyu"].input_resize == PROTOCOLS["nyu-p2net"].input_resize == "lanczos"
    assert PROTOCOLS["scannet"].input_resize == "lanczos" and PROTOCOLS["synthetic"].input_resize == "bilinear"
    rgb = np.random.default_rng(0).integers(0, 256, (120, 160, 3), dtype=np.uint8)
    rgb[:, 80:] = 255   # a sharp edge: LANCZOS rings next to it, an antialiased bilinear filter does not
    image = torch.from_numpy(rgb).permute(2, 0, 1).float()[None] / 255
    K = torch.tensor([[150.0, 0, 79.5], [0, 150.0, 59.5], [0, 0, 1]])
    model = RecordingDepth()
    predict_depth(model, image, K, resize="lanczos")
    reference = np.asarray(Image.fromarray(rgb).resize((NET_W, NET_H), Image.LANCZOS)).astype(np.float32) / 255
    torch.testing.assert_close(model.seen[0].permute(1, 2, 0), torch.from_numpy(reference), rtol=0, atol=1e-7)
    lanczos = model.seen.clone()
    predict_depth(model, image, K)   # bilinear by default
    assert 0.003 < (model.seen - lanczos).abs().max() < 0.5
    with pytest.raises(ValueError, match="resize"):
        predict_depth(model, image, K, resize="cubic")


def test_constant_scene_is_scored_perfect_after_median_scaling():
    sample, _ = plane_sample(tilt=0.0)
    sample["depth_gt"][:] = 2.5
    protocol = EvalProtocol("exact-only", structure_labels=("exact",))
    results = evaluate_model(ConstantDepth(0.5), [sample], protocol=protocol, progress=False)
    assert results["depth"]["abs_rel"] < 1e-6 and results["depth"]["a1"] == 1.0
    assert results["depth"]["scale_ratio_median"] == pytest.approx(5.0)
    assert results["flatness"]["exact"]["avg_dev"] < 1e-6


def test_write_evaluation_files(tmp_path):
    sample, _ = plane_sample()
    results = evaluate_model(ConstantDepth(), [sample], protocol=EvalProtocol("t", structure_labels=("exact",)),
                             progress=False, examples=1)
    written = write_evaluation(results, tmp_path, name="const")
    summary = json.loads(written["metrics"].read_text())
    assert summary["depth"]["num_images"] == 1 and "exact" in summary["flatness"]
    assert len(list(csv.DictReader(written["per_image"].open()))) == 1
    report = written["report"].read_text()
    assert "**const**" in report and "published" not in report  # no published rows off the NYU protocol
    figures = sorted((tmp_path / "figures").glob("*.png"))
    assert [f.name for f in figures] == ["plane0_depth.png", "plane0_structure_exact.png"]
    height, width, _ = cv2.imread(str(figures[0])).shape
    assert height > 2 * 120 and width > 4 * 2 * 160  # 120x160 panels drawn at 240x320, titles and colour bars


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    from plnet_plugin.baseline.checkpoint import save_checkpoint
    from plnet_plugin.baseline.config import TrainConfig
    from plnet_plugin.baseline.model import build_sfm_model
    from plnet_plugin.baseline.plugins import make_plugin_manager

    root = tmp_path_factory.mktemp("ckpt")
    config = TrainConfig(method="plnet", dataset="synthetic", height=NET_H, width=NET_W, data=str(root),
                         out=str(root / "run"), device="cpu").resolve()
    torch.manual_seed(0)
    model = build_sfm_model(config, make_plugin_manager(config.plugins, config.entry_points))
    return save_checkpoint({"config": config.to_dict(), "model": model.state_dict()}, root / "run" / "checkpoints" / "last.pt")


def write_nyu2_test(root, count=2):
    folder = root / "nyu2_test"
    folder.mkdir(parents=True)
    for i in range(count):
        rgb = np.zeros((480, 640, 3), np.uint8)
        rgb[:, :320] = (200, 60, 60)
        rgb[:, 320:] = (60, 60, 200)
        rgb[240:, :] //= 2
        cv2.imwrite(str(folder / f"{i:05d}_colors.png"), rgb[..., ::-1])
        depth = np.full((480, 640), 2500 + 300 * i, np.uint16)
        cv2.imwrite(str(folder / f"{i:05d}_depth.png"), depth)
    return root


def test_plnet_eval_on_nyu_layout_reports_published_rows(tmp_path, checkpoint, capsys):
    data = write_nyu2_test(tmp_path / "nyu")
    out = tmp_path / "eval"
    assert cli.main(["eval", "--checkpoint", str(checkpoint), "--data", str(data), "--out", str(out),
                     "--figures", "1", "--no-progress", "--device", "cpu"]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[1].startswith("plane (pseudo instances): Avg Dev ") and " R_plane " in printed[1]
    assert printed[2].startswith("line (pseudo instances): Avg Dev ") and " R_line " in printed[2]
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["protocol"] == "nyu" and summary["depth"]["num_images"] == 2
    assert summary["flatness"]["pseudo"]["num_instances"] > 0
    report = (out / "report.md").read_text()
    assert "PLNet (3 frames) (published, PLNet Tab. 1)" in report and "published, PLNet Tab. 2" in report
    assert (out / "figures" / "00000_depth.png").is_file()
    assert sorted(p.name for p in (out / "priors").iterdir())[:2] == ["00000_line.png", "00000_seg.png"]


def test_plnet_eval_on_synthetic_scores_exact_and_pseudo(tmp_path, checkpoint):
    from plnet_plugin.data.synthetic import write_synthetic_dataset

    write_synthetic_dataset(tmp_path / "synth", "test", scenes=1, frames=2, height=96, width=128, progress=False)
    out = tmp_path / "eval"
    assert cli.main(["eval", "--checkpoint", str(checkpoint), "--data", str(tmp_path / "synth"), "--out", str(out),
                     "--figures", "0", "--no-progress", "--device", "cpu"]) == 0
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["protocol"] == "synthetic"
    assert set(summary["flatness"]) == {"pseudo", "exact"} and summary["flatness"]["exact"]["num_reliable"] > 0
    # the generator's planes are exact: their ground-truth deviation is rounding of the 16-bit depth PNG
    assert summary["flatness"]["exact"]["gt_avg_dev"] < 2e-3
    rows = list(csv.DictReader((out / "per_image.csv").open()))
    assert len(rows) == 2 and "plane_exact_avg_dev" in rows[0]


def test_plnet_predict_writes_depth_png_and_ply(tmp_path, checkpoint):
    images = tmp_path / "images"
    images.mkdir()
    rng = np.random.default_rng(0)
    for name in ("a.png", "b.jpg"):
        cv2.imwrite(str(images / name), rng.integers(0, 256, (50, 70, 3), dtype=np.uint8))
    out = tmp_path / "pred"
    assert cli.main(["predict", str(images), "--checkpoint", str(checkpoint), "--out", str(out), "--planar",
                     "--max-depth", "1e9", "--intrinsics", "60", "60", "35", "25", "--device", "cpu"]) == 0
    depth_mm = cv2.imread(str(out / "a_depth.png"), cv2.IMREAD_UNCHANGED)
    assert depth_mm.dtype == np.uint16 and depth_mm.shape == (50, 70)
    header = read_ply_header(out / "a.ply")
    assert header["format"] == "binary_little_endian" and header["vertex"] == 50 * 70
    dtype = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
    vertices = np.frombuffer((out / "a.ply").read_bytes()[header["header_bytes"]:], dtype=dtype)
    assert len(vertices) == 50 * 70
    np.testing.assert_allclose(vertices["z"], depth_mm.reshape(-1) / 1000.0, atol=6e-4)
    rgb = cv2.imread(str(images / "a.png"))[..., ::-1].reshape(-1, 3)
    assert np.array_equal(np.stack([vertices["red"], vertices["green"], vertices["blue"]], 1), rgb)
    # x = (u - cx) / fx * z at pixel (row 10, col 3)
    v = vertices[10 * 70 + 3]
    assert v["x"] == pytest.approx((3 - 35) / 60 * v["z"], rel=1e-5)
    assert np.load(out / "b_coeff.npy").shape == (3, NET_H, NET_W) and (out / "b_normal.png").is_file()


def test_write_ply_rejects_bad_shapes(tmp_path):
    with pytest.raises(ValueError, match="points"):
        write_ply(tmp_path / "x.ply", np.zeros((4, 2)))
    with pytest.raises(ValueError, match="colors"):
        write_ply(tmp_path / "x.ply", np.zeros((4, 3)), np.zeros((4, 3)))


@pytest.mark.filterwarnings("ignore::FutureWarning", "ignore::UserWarning")
@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
def test_export_round_trip_matches_eager(tmp_path, checkpoint, fmt):
    from plnet_plugin.baseline.checkpoint import load_depth_model

    out = tmp_path / ("depth.onnx" if fmt == "onnx" else "depth.pt")
    assert cli.main(["export", "--checkpoint", str(checkpoint), "--format", fmt, "--out", str(out)]) == 0
    model, _ = load_depth_model(checkpoint)
    image = torch.rand(2, 3, NET_H, NET_W, generator=torch.Generator().manual_seed(1))
    K = torch.tensor([[[70.0, 0, 45.0], [0, 65.0, 33.0], [0, 0, 1]], [[90.0, 0, 50.0], [0, 90.0, 30.0], [0, 0, 1]]])
    with torch.no_grad():
        eager = model(image, K)[0]["depth"]
    if fmt == "onnx":
        ort = pytest.importorskip("onnxruntime")
        session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
        exported = torch.from_numpy(session.run(None, {"image": image.numpy(), "K": K.numpy()})[0])
    else:
        exported = torch.jit.load(str(out))(image, K)
    assert exported.shape == (2, 1, NET_H, NET_W)
    torch.testing.assert_close(exported, eager, rtol=1e-4, atol=1e-5)
    assert not torch.allclose(eager[0], eager[1])  # the two cameras give different depth: K is an input


def test_exact_line_support_drops_the_background_side_of_an_occluding_edge():
    from plnet_plugin.evaluation import exact_line_support

    height, width = 120, 160
    K = torch.tensor([[150.0, 0, 79.5], [0, 150.0, 59.5], [0, 0, 1]])
    rays = pixel_rays(K[None], height, width)[0]
    depth = torch.full((height, width), 2.0)
    depth[:, 80:] = 4.0  # the near surface ends at u = 79.5, i.e. x = 0 at Z = 2
    line_gt = torch.zeros(height, width, dtype=torch.int64)
    line_gt[10:110, 79:81] = 1  # a 2-px strip on the edge
    top, bottom = (10 - 59.5) / 150 * 2, (109 - 59.5) / 150 * 2
    p3d = torch.tensor([[[0.0, top, 2.0], [0.0, bottom, 2.0]]])
    kept = exact_line_support(line_gt, depth, rays, p3d, K)
    assert (kept[10:110, 79] == 1).all() and (kept[:, 80] == 0).all()
    assert kept.sum() == 100


def write_pose_pairs(root, rng):
    poses = {}
    for frame, angle in (("0", 0.0), ("10", 0.2), ("20", 0.4)):
        pose = np.eye(4)
        pose[:3, :3] = cv2.Rodrigues(np.array([0.0, angle, 0.0]))[0]
        pose[:3, 3] = (0.1 * float(frame) / 10, 0.0, 0.02)
        poses[frame] = pose
        for sub in ("pose", "color"):
            (root / "scene0001_00" / sub).mkdir(parents=True, exist_ok=True)
        np.savetxt(root / "scene0001_00" / "pose" / f"{frame}.txt", pose)
        cv2.imwrite(str(root / "scene0001_00" / "color" / f"{frame}.jpg"), rng.integers(0, 256, (48, 64, 3), dtype=np.uint8))
    (root / "pairs.txt").write_text("scene0001_00 0 10\nscene0001_00 10 20\n")
    return poses


class IdentityPose(nn.Module):
    def forward(self, earlier, later):
        assert earlier.shape == later.shape == (1, 3, NET_H, NET_W)
        return torch.eye(4).expand(earlier.shape[0], 4, 4)


def test_evaluate_pose_equals_direct_pose_errors(tmp_path):
    from plnet_plugin.data import ScanNetPoseTest
    from plnet_plugin.evaluation import evaluate_pose

    poses = write_pose_pairs(tmp_path, np.random.default_rng(0))
    results = evaluate_pose(IdentityPose(), ScanNetPoseTest(tmp_path), NET_H, NET_W, progress=False)
    T_gt = torch.from_numpy(np.stack([np.linalg.solve(poses["10"], poses["0"]), np.linalg.solve(poses["20"], poses["10"])]))
    direct = metrics.pose_errors(T_gt, torch.eye(4, dtype=torch.float64).expand(2, 4, 4))
    torch.testing.assert_close(results["rot_deg"], direct["rot_deg"])
    assert results["mean_rot_deg"] == pytest.approx(np.degrees(0.2), rel=1e-6)  # each pair turns 0.2 rad about y
    torch.testing.assert_close(results["t_cm"], direct["t_cm"])
    assert results["num_pairs"] == 2 and results["per_pair"][1]["name"] == "scene0001_00 10 20"


def test_plnet_eval_scannet_pose_writes_metrics(tmp_path, checkpoint):
    write_pose_pairs(tmp_path / "pose", np.random.default_rng(1))
    out = tmp_path / "eval"
    assert cli.main(["eval", "--checkpoint", str(checkpoint), "--data", str(tmp_path / "pose"), "--dataset",
                     "scannet-pose", "--out", str(out), "--no-progress", "--device", "cpu"]) == 0
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["num_pairs"] == 2 and np.isfinite(summary["mean_rot_deg"])
    assert len(list(csv.DictReader((out / "per_pair.csv").open()))) == 2
    assert "| mean |" in (out / "report.md").read_text()


def test_build_test_dataset_recognises_each_layout(tmp_path):
    from plnet_plugin.evaluation import build_test_dataset

    nyu = write_nyu2_test(tmp_path / "nyu", count=1)
    dataset, protocol = build_test_dataset("auto", nyu)
    assert type(dataset).__name__ == "NYUDepthV2Test" and protocol == "nyu"
    assert build_test_dataset("auto", nyu, protocol="p2net")[1] == "nyu-p2net"
    flat = tmp_path / "scannet"
    flat.mkdir()
    cv2.imwrite(str(flat / "scene0000_00_color_000000.jpg"), np.zeros((24, 32, 3), np.uint8))
    cv2.imwrite(str(flat / "scene0000_00_depth_000000.png"), np.ones((12, 16), np.uint16))
    dataset, protocol = build_test_dataset("auto", flat)
    assert type(dataset).__name__ == "ScanNetDepthTest" and protocol == "scannet"
    with pytest.raises(ValueError, match="nowhere' does not exist"):
        build_test_dataset("auto", tmp_path / "nowhere")
    (tmp_path / "unknown").mkdir()
    with pytest.raises(ValueError, match="cannot tell the dataset layout .*; pass --dataset"):
        build_test_dataset("auto", tmp_path / "unknown")
