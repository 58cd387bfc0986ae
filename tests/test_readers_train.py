"""Training readers on tiny fixtures written in their real on-disk layouts."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from plnet_plugin.data.augment import AugmentConfig
from plnet_plugin.data.folder import FolderVideo
from plnet_plugin.data.nyu_train import NYUDepthV2Train
from plnet_plugin.data.sequence import (
    SYNTHETIC_FRAME_STEP,
    SequenceDataset,
    SyntheticIndoor,
    collate_samples,
    frame_offsets,
    read_intrinsics,
    read_poses,
)

HEIGHT, WIDTH = 24, 32
K_STORED = np.array([[30.0, 0.0, 14.2], [0.0, 31.0, 11.7], [0.0, 0.0, 1.0]])


def _frame_rgb(frame: int, height: int = HEIGHT, width: int = WIDTH) -> np.ndarray:
    """A frame whose red channel encodes its number and whose left quarter is bright."""
    rgb = np.zeros((height, width, 3), np.uint8)
    rgb[..., 0] = 10 * frame
    rgb[:, : width // 4, 1] = 200
    rgb[..., 2] = np.linspace(0, 255, width, dtype=np.uint8)[None]
    return rgb


def _write_rgb(path: Path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def _write_png16(path: Path, array: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), array.astype(np.uint16))


def _project(K: np.ndarray, X: np.ndarray) -> np.ndarray:
    x = X @ K.T
    return x[..., :2] / x[..., 2:]


LINE_P3D = np.array([[[-0.5, -0.3, 2.0], [0.6, -0.25, 2.5]], [[0.1, 0.4, 3.0], [0.15, -0.4, 3.0]]])


def write_layout_scene(folder: Path, frames: int = 8, skip: tuple[int, ...] = ()) -> None:
    """A scene in the design layout: rgb, depth (mm), planes, lines, intrinsics, poses."""
    for f in range(frames):
        if f in skip:
            continue
        _write_rgb(folder / "rgb" / f"{f:06d}.png", _frame_rgb(f))
        depth = np.full((HEIGHT, WIDTH), 1000 + 100 * f, np.uint16)
        depth[0, :] = 0
        _write_png16(folder / "depth" / f"{f:06d}.png", depth)
        planes = np.zeros((HEIGHT, WIDTH), np.uint16)
        planes[:, : WIDTH // 4] = 300  # 16-bit ids beyond 255 survive
        planes[HEIGHT // 2 :, WIDTH // 2 :] = 2
        _write_png16(folder / "planes" / f"{f:06d}.png", planes)
        segments = [{"p3d": s.tolist(), "p2d": _project(K_STORED, s).tolist()} for s in LINE_P3D]
        (folder / "lines").mkdir(exist_ok=True)
        (folder / "lines" / f"{f:06d}.json").write_text(json.dumps({"segments": segments}))
    fx, fy, cx, cy = K_STORED[0, 0], K_STORED[1, 1], K_STORED[0, 2], K_STORED[1, 2]
    (folder / "intrinsics.txt").write_text(f"{fx} {fy} {cx} {cy} {WIDTH} {HEIGHT}\n")
    poses = np.tile(np.eye(4), (frames, 1, 1))
    poses[:, 0, 3] = 0.05 * np.arange(frames)
    (folder / "poses.txt").write_text("\n".join(" ".join(map(str, p[:3].ravel())) for p in poses) + "\n")


@pytest.fixture
def layout_root(tmp_path: Path) -> Path:
    write_layout_scene(tmp_path / "train" / "scene_a", frames=8)
    write_layout_scene(tmp_path / "train" / "scene_b", frames=6, skip=(3,))
    return tmp_path


def _frame_of(color: torch.Tensor) -> int:
    """Frame number encoded in the red channel of a (3, H, W) frame."""
    return round(float(color[0].mean()) * 255 / 10)


def test_frame_offsets_order_and_validation():
    assert frame_offsets(1, 4) == ()
    assert frame_offsets(3, 2) == (-2, 2)
    assert frame_offsets(5, 10) == (-20, -10, 10, 20)
    with pytest.raises(ValueError, match="frames"):
        frame_offsets(4, 1)
    with pytest.raises(ValueError, match="frame_step"):
        frame_offsets(3, 0)


def test_index_keeps_targets_whose_sources_exist(layout_root: Path):
    ds = SequenceDataset(layout_root, "train", frames=3, frame_step=2)
    # scene_a frames 0..7: targets 2..5; scene_b frames {0,1,2,4,5}: t-2, t+2 present only for t=2
    assert [ds.target(i) for i in range(len(ds))] == [("scene_a", t) for t in range(2, 6)] + [("scene_b", 2)]
    sample = ds[1]
    assert [_frame_of(c) for c in sample["color"]] == [3, 1, 5]
    assert sample["offsets"].tolist() == [-2, 2]
    assert sample["image_path"].endswith("scene_a/rgb/000003.png")
    five = SequenceDataset(layout_root, frames=5, frame_step=1, scenes=["scene_a"])
    assert [five.target(i)[1] for i in range(len(five))] == [2, 3, 4, 5]
    assert [_frame_of(c) for c in five[0]["color"]] == [2, 0, 1, 3, 4]


def test_clip_options_explicit_offsets_and_the_options_object(layout_root: Path):
    from plnet_plugin.data.options import ClipOptions

    ds = SequenceDataset(layout_root, "train", offsets=(-2, 1), scenes=["scene_a"])
    # scene_a frames 0..7: t-2 and t+1 exist for t = 2..6
    assert ds.offsets == (-2, 1) and ds.frames == 3 and [ds.target(i)[1] for i in range(len(ds))] == [2, 3, 4, 5, 6]
    assert [_frame_of(c) for c in ds[0]["color"]] == [2, 0, 3]
    options = ClipOptions(height=12, width=16, frames=5, frame_step=1, seed=4)
    by_object = SequenceDataset(layout_root, scenes=["scene_a"], options=options, augment=True)
    by_fields = SequenceDataset(layout_root, scenes=["scene_a"], height=12, width=16, frames=5, frame_step=1, seed=4,
                                augment=True)
    assert by_object.offsets == by_fields.offsets == (-2, -1, 1, 2)
    assert torch.equal(by_object[1]["color_aug"], by_fields[1]["color_aug"])
    assert SyntheticIndoor(layout_root).offsets == (-5, 5) == (-SYNTHETIC_FRAME_STEP, SYNTHETIC_FRAME_STEP)
    assert NYUDepthV2Train.default_size == (288, 384)
    with pytest.raises(ValueError, match="distinct and non-zero"):
        ClipOptions(offsets=(0, 2))
    with pytest.raises(TypeError, match="unknown reader option"):
        SequenceDataset(layout_root, heigth=12)


def test_sample_fields_follow_the_contract(layout_root: Path):
    ds = SyntheticIndoor(layout_root, frames=3, frame_step=1)
    s = ds[0]
    assert s["color"].shape == (3, 3, HEIGHT, WIDTH) and s["color"].dtype == torch.float32
    assert 0.0 <= s["color"].min() and s["color"].max() <= 1.0
    assert s["color_aug"].shape == s["color"].shape
    assert s["K"].dtype == torch.float32 and torch.allclose(s["K"], torch.from_numpy(K_STORED).float())
    assert s["offsets"].dtype == torch.int64
    assert s["crop_box"].tolist() == [0, 0, HEIGHT, WIDTH]
    # depth: 16-bit millimetres -> metres, 0 stays invalid
    frame = ds.target(0)[1]
    assert s["depth_gt"].shape == (1, HEIGHT, WIDTH)
    assert torch.allclose(s["depth_gt"][0, 1:], torch.tensor(1.0 + 0.1 * frame))
    assert (s["depth_gt"][0, 0] == 0).all()
    assert s["plane_gt"].dtype == torch.int64 and set(s["plane_gt"].unique().tolist()) == {0, 2, 300}
    assert s["pose_gt"].shape == (3, 4, 4)
    assert torch.allclose(s["pose_gt"][:, 0, 3], 0.05 * torch.tensor([frame, frame - 1, frame + 1]).float())
    assert s["line_gt"].dtype == torch.int64 and set(s["line_gt"].unique().tolist()) == {0, 1, 2}
    assert "lines" not in s  # variable-length ground truth only for frames=1
    assert s["flipped"] is False and s["index"] == 0


def test_resize_scales_intrinsics_maps_and_lines(layout_root: Path):
    ds = SequenceDataset(layout_root, height=12, width=48, frames=1)
    s = ds[0]
    K = s["K"].double().numpy()
    expected = K_STORED * np.array([[48 / WIDTH], [12 / HEIGHT], [1.0]])
    assert np.allclose(K, expected, atol=1e-5)
    assert s["color"].shape == (1, 3, 12, 48)
    assert s["depth_gt"].shape == (1, 12, 48) and s["plane_gt"].shape == (12, 48)
    # nearest-neighbour label maps keep their ids and land where the image content does
    assert set(s["plane_gt"].unique().tolist()) == {0, 2, 300}
    assert (s["plane_gt"][:, :12] == 300).all() and (s["color"][0, 1, :, :12] > 0.7).all()
    # 3-D line endpoints project with the new K onto the rescaled 2-D endpoints
    lines = s["lines"]
    assert lines["p2d"].shape == (2, 2, 2) and lines["p3d"].shape == (2, 2, 3)
    assert np.allclose(_project(K, lines["p3d"].double().numpy()), lines["p2d"].numpy(), atol=1e-3)


def test_flip_keeps_geometry_and_labels_with_the_image(layout_root: Path):
    seen = []

    def prepare(sample):
        # a prior-like label map computed from the un-flipped image: 1 where green is bright
        sample["plane_labels"] = (sample["color"][0, 1] > 0.5).long()
        seen.append(sample["plane_labels"].clone())

    always = AugmentConfig(flip_prob=1.0, jitter_prob=0.0)
    flipped = SequenceDataset(layout_root, frames=1, augment=always, prepare=prepare)[0]
    plain = SequenceDataset(layout_root, frames=1, prepare=prepare)[0]
    assert flipped["flipped"] and not plain["flipped"]
    assert torch.equal(flipped["color"], plain["color"].flip(-1))
    assert torch.equal(flipped["color_aug"], flipped["color"])
    for key in ("depth_gt", "plane_gt", "line_gt", "plane_labels"):
        assert torch.equal(flipped[key], plain[key].flip(-1)), key
    # the prepared labels still match the (now flipped) image content
    assert torch.equal(flipped["plane_labels"], (flipped["color"][0, 1] > 0.5).long())
    assert torch.equal(seen[0], seen[1])  # prepare ran before the flip
    # a 3-D point projects to u with K; its mirror projects to W-1-u with the flipped K
    X = np.array([0.2, -0.1, 2.0])
    u, v = _project(plain["K"].double().numpy(), X)
    u_f, v_f = _project(flipped["K"].double().numpy(), X * [-1, 1, 1])
    assert np.allclose([u_f, v_f], [WIDTH - 1 - u, v], atol=1e-4)
    K_f = flipped["K"].double().numpy()
    reprojected = _project(K_f, flipped["lines"]["p3d"].double().numpy())
    assert np.allclose(reprojected, flipped["lines"]["p2d"].numpy(), atol=1e-3)


def test_jitter_is_shared_by_frames_and_reproducible(tmp_path: Path):
    # all frames of this scene are the same picture, so a shared jitter keeps them equal
    scene = tmp_path / "train" / "still"
    for f in range(5):
        _write_rgb(scene / "rgb" / f"{f:06d}.png", _frame_rgb(3))
    (scene / "intrinsics.txt").write_text("30 31 14.2 11.7 32 24\n")
    config = AugmentConfig(flip_prob=0.5, jitter_prob=1.0)
    ds = SequenceDataset(tmp_path, frames=3, augment=config, seed=7)
    s = ds[1]
    assert not torch.allclose(s["color_aug"], s["color"])
    assert torch.equal(s["color_aug"][0], s["color_aug"][1]) and torch.equal(s["color_aug"][1], s["color_aug"][2])
    assert torch.equal(s["color"][0], s["color"][2])
    again = SequenceDataset(tmp_path, frames=3, augment=config, seed=7)[1]
    assert torch.equal(again["color_aug"], s["color_aug"])
    other_seed = SequenceDataset(tmp_path, frames=3, augment=config, seed=8)[1]
    assert not torch.equal(other_seed["color_aug"], s["color_aug"])
    ds.set_epoch(1)
    assert not torch.equal(ds[1]["color_aug"], s["color_aug"])
    ds.set_epoch(0)
    assert torch.equal(ds[1]["color_aug"], s["color_aug"])


def test_dataloader_with_two_workers_matches_single_process(layout_root: Path):
    ds = SyntheticIndoor(layout_root, height=12, width=16, frames=3, frame_step=1, augment=True, seed=3)
    single = list(DataLoader(ds, batch_size=2, num_workers=0))
    workers = list(DataLoader(ds, batch_size=2, num_workers=2))
    assert len(single) == len(workers) == 4  # 6 + 1 targets
    for a, b in zip(single, workers):
        assert a.keys() == b.keys()
        for key in ("color", "color_aug", "K", "depth_gt", "plane_gt", "line_gt", "pose_gt", "flipped"):
            assert torch.equal(a[key], b[key]), key
        assert a["color"].shape[1:] == (3, 3, 12, 16)
    flips = torch.cat([b["flipped"] for b in single])
    assert 0 < int(flips.sum()) < len(flips)


def test_collate_samples_keeps_lines_as_a_list(layout_root: Path):
    ds = SequenceDataset(layout_root, frames=1)
    batch = next(iter(DataLoader(ds, batch_size=3, collate_fn=collate_samples)))
    assert batch["color"].shape == (3, 1, 3, HEIGHT, WIDTH)
    assert isinstance(batch["lines"], list) and len(batch["lines"]) == 3
    assert batch["lines"][0]["p3d"].shape == (2, 2, 3)


def test_layout_errors_name_the_problem(tmp_path: Path, layout_root: Path):
    with pytest.raises(ValueError, match="split"):
        SequenceDataset(layout_root, split="val")
    with pytest.raises(ValueError, match="scene_z"):
        SequenceDataset(layout_root, scenes=["scene_z"])
    with pytest.raises(ValueError, match="augment"):
        SequenceDataset(layout_root, augment="yes")
    with pytest.raises(ValueError, match="height and width"):
        SequenceDataset(layout_root, height=10)
    broken = tmp_path / "broken" / "train" / "s"
    _write_rgb(broken / "rgb" / "000000.png", _frame_rgb(0))
    with pytest.raises(ValueError, match="intrinsics.txt"):
        SequenceDataset(tmp_path / "broken")


def test_read_intrinsics_and_poses_formats(tmp_path: Path):
    (tmp_path / "a.txt").write_text("500 510 320 240 640 480")
    K, size = read_intrinsics(tmp_path / "a.txt")
    assert size == (480, 640) and K[0, 0] == 500 and K[1, 2] == 240
    (tmp_path / "b.txt").write_text("500 0 320\n0 510 240\n0 0 1\n")
    K3, size3 = read_intrinsics(tmp_path / "b.txt")
    assert size3 is None and np.array_equal(K3, K)
    (tmp_path / "c.txt").write_text("1 2 3")
    with pytest.raises(ValueError, match="fx fy cx cy"):
        read_intrinsics(tmp_path / "c.txt")
    pose = np.arange(16, dtype=float).reshape(4, 4)
    pose[3] = (0, 0, 0, 1)
    (tmp_path / "p.txt").write_text(" ".join(map(str, pose.ravel())) + "\n" + " ".join(map(str, pose[:3].ravel())))
    assert np.array_equal(read_poses(tmp_path / "p.txt"), np.stack([pose, pose]))


# NYU Depth V2, preprocessed training layout ----------------------------------------------------


def write_nyu_scene(folder: Path, frames: list[int], depth_for: tuple[int, ...] = ()) -> None:
    for f in frames:
        rgb = np.zeros((480, 640, 3), np.uint8)
        rgb[16:-16, 16:-16, 0] = 10 * (f % 25)  # the border is cropped away
        rgb[16:-16, 16:176, 1] = 200
        _write_rgb(folder / f"{f:05d}.jpg", rgb)
        if f in depth_for:
            depth = np.zeros((480, 640), np.uint16)
            depth[16:-16, 16:-16] = 2500
            _write_png16(folder / f"{f:05d}.png", depth)


def test_nyu_crop_intrinsics_equal_reference_values(tmp_path: Path):
    write_nyu_scene(tmp_path / "bedroom_0001", [0, 10, 20], depth_for=(10,))
    ds = NYUDepthV2Train(tmp_path)
    assert len(ds) == 1 and ds.target(0) == ("bedroom_0001", 10)
    s = ds[0]
    assert s["color"].shape == (3, 3, 288, 384)
    assert s["crop_box"].tolist() == [16, 16, 448, 608]
    K = s["K"]
    assert torch.allclose(K[0, 0], torch.tensor(327.70), atol=0.005)
    assert torch.allclose(K[1, 1], torch.tensor(333.94), atol=0.005)
    assert torch.allclose(K[0, 2], torch.tensor(195.53), atol=0.005)
    assert torch.allclose(K[1, 2], torch.tensor(152.83), atol=0.005)
    # the 16-px border is gone: no black rim left; the bright band was 160 of 608 cropped columns
    assert s["color"][0, 0].min() > 0.2
    assert (s["color"][0, 1, :, :99] > 0.7).all() and (s["color"][0, 1, :, 103:] < 0.1).all()
    assert torch.allclose(s["depth_gt"], torch.tensor(2.5))
    assert [_frame_of(c) for c in s["color"]] == [10, 0, 20]


def test_nyu_offsets_count_raw_frame_numbers_and_split_file(tmp_path: Path):
    write_nyu_scene(tmp_path / "train" / "kitchen_0003", [0, 10, 20, 25, 30, 40, 50])
    ds = NYUDepthV2Train(tmp_path, split="train", height=56, width=76)
    assert [ds.target(i)[1] for i in range(len(ds))] == [10, 20, 30, 40]
    assert "depth_gt" not in ds[0]
    five = NYUDepthV2Train(tmp_path, split="train", height=56, width=76, frames=5)
    assert [five.target(i)[1] for i in range(len(five))] == [20, 30]
    assert five[0]["offsets"].tolist() == [-20, -10, 10, 20]
    split = tmp_path / "split.txt"
    split.write_text("kitchen_0003 30\nkitchen_0003 25 l\nkitchen_0003 50\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        listed = NYUDepthV2Train(tmp_path, split="train", height=56, width=76, split_file=split)
    assert [listed.target(i)[1] for i in range(len(listed))] == [30]
    assert any("2 of 3 targets" in str(w.message) for w in caught)
    split.write_text("dining_0001 10\n")
    with pytest.raises(ValueError, match="dining_0001"):
        NYUDepthV2Train(tmp_path, split="train", split_file=split)


# A plain folder of video frames -----------------------------------------------------------------


def test_folder_of_folders_sorted_by_name_with_matrix_intrinsics(tmp_path: Path):
    names = ["frame_b.jpg", "frame_a.jpg", "frame_d.png", "frame_c.jpg"]  # sorted: a b c d
    for name, value in zip(names, (1, 0, 3, 2)):
        _write_rgb(tmp_path / "walk1" / name, _frame_rgb(value))
    for value in range(4):
        _write_rgb(tmp_path / "walk2" / f"img{value}.png", _frame_rgb(value + 10))
    (tmp_path / "walk1" / "notes.txt").write_text("ignored")
    (tmp_path / "intrinsics.txt").write_text("60 0 15.5\n0 62 11.5\n0 0 1\n")
    ds = FolderVideo(tmp_path, frames=3, frame_step=1, height=12, width=16)
    assert len(ds) == 4
    assert [_frame_of(c) for c in ds[0]["color"]] == [1, 0, 2]
    assert [_frame_of(c) for c in ds[3]["color"]] == [12, 11, 13]
    # a 3x3 matrix refers to the frames' own size (32x24): scaled to 16x12
    assert torch.allclose(ds[0]["K"], torch.tensor([[30.0, 0, 7.75], [0, 31.0, 5.75], [0, 0, 1]]))
    assert "depth_gt" not in ds[0]
    only = FolderVideo(tmp_path, scenes=["walk2"], frames=5, frame_step=1)
    assert len(only) == 0


def test_flat_folder_with_per_size_intrinsics(tmp_path: Path):
    for value in range(6):
        _write_rgb(tmp_path / f"{value:03d}.jpg", _frame_rgb(value))
    (tmp_path / "cam.txt").write_text("120 124 62 46 128 96\n")  # given at 128x96, frames are 32x24
    ds = FolderVideo(tmp_path, frames=3, frame_step=2, intrinsics=tmp_path / "cam.txt")
    assert len(ds) == 2
    assert torch.allclose(ds[0]["K"], torch.tensor([[30.0, 0, 15.5], [0, 31.0, 11.5], [0, 0, 1]]))
    with pytest.raises(ValueError, match="intrinsics"):
        FolderVideo(tmp_path)


def test_cached_prior_labels_follow_resize_and_flip(layout_root: Path):
    from plnet_plugin.priors.sampler import PriorMaskSampler

    scene = layout_root / "train" / "scene_a"
    seg = np.zeros((HEIGHT, WIDTH), np.uint16)
    seg[:, : WIDTH // 4] = 700  # the bright-green quarter of the frame
    line = np.zeros((HEIGHT, WIDTH), np.uint16)
    line[5, 3:20] = 4
    for f in range(8):
        _write_png16(scene / "priors" / f"{f:06d}_seg.png", seg)
        _write_png16(scene / "priors" / f"{f:06d}_line.png", line)
    prepare = PriorMaskSampler(cache=True, write_cache=False)
    always = AugmentConfig(flip_prob=1.0, jitter_prob=0.0)
    kwargs = {"height": 12, "width": 16, "frames": 3, "frame_step": 1, "scenes": ["scene_a"], "prepare": prepare}
    plain = SequenceDataset(layout_root, **kwargs)[0]
    flipped = SequenceDataset(layout_root, augment=always, **kwargs)[0]
    assert plain["plane_labels"].shape == (12, 16) and plain["plane_labels"].dtype == torch.int64
    assert set(plain["plane_labels"].unique().tolist()) == {0, 700}
    for key in ("plane_labels", "line_labels"):
        assert torch.equal(flipped[key], plain[key].flip(-1)), key
    # in both, the label region sits on the bright-green image region
    for s in (plain, flipped):
        assert torch.equal(s["plane_labels"] == 700, s["color"][0, 1] > 0.5)


def test_ground_truth_of_another_size_is_an_error(layout_root: Path):
    _write_png16(layout_root / "train" / "scene_a" / "depth" / "000002.png", np.ones((12, 16), np.uint16))
    ds = SequenceDataset(layout_root, frames=3, frame_step=2, scenes=["scene_a"])
    with pytest.raises(ValueError, match="000002.png is 16x12"):
        ds[0]


def _warp_error(sample: dict, source: int) -> float:
    """Median colour error of the target rebuilt from a source frame with depth_gt, K and pose_gt."""
    K, depth, pose = sample["K"].double(), sample["depth_gt"][0].double(), sample["pose_gt"].double()
    height, width = depth.shape
    v, u = torch.meshgrid(torch.arange(height, dtype=torch.float64), torch.arange(width, dtype=torch.float64),
                          indexing="ij")
    points = torch.linalg.inv(K) @ torch.stack([u, v, torch.ones_like(u)]).reshape(3, -1) * depth.reshape(1, -1)
    relative = torch.linalg.inv(pose[source]) @ pose[0]  # target camera -> source camera
    moved = relative[:3, :3] @ points + relative[:3, 3:]
    pixels = K @ moved
    uv = pixels[:2] / pixels[2:].clamp(min=1e-6)
    grid = torch.stack([2 * uv[0] / (width - 1) - 1, 2 * uv[1] / (height - 1) - 1], -1).reshape(1, height, width, 2)
    warped = torch.nn.functional.grid_sample(sample["color"][source][None].double(), grid, align_corners=True)[0]
    valid = (depth > 0) & (grid[0].abs() < 0.95).all(-1) & (moved[2].reshape(height, width) > 0.1)
    return float((warped - sample["color"][0].double()).abs().mean(0)[valid].median())


def test_depth_pose_and_intrinsics_stay_consistent_through_resize_and_flip(tmp_path: Path):
    from plnet_plugin.data import write_synthetic_dataset

    write_synthetic_dataset(tmp_path, "train", scenes=1, frames=7, height=60, width=80, progress=False)
    kwargs = {"height": 48, "width": 64, "frames": 3, "frame_step": 3}
    plain = SyntheticIndoor(tmp_path, **kwargs)[0]
    flipped = SyntheticIndoor(tmp_path, augment=AugmentConfig(flip_prob=1.0, jitter_prob=0.0), **kwargs)[0]
    assert flipped["flipped"]
    for sample in (plain, flipped):
        for source in (1, 2):
            assert _warp_error(sample, source) < 0.03
    # mirroring the images without mirroring the poses breaks the geometry
    wrong = dict(flipped, pose_gt=plain["pose_gt"])
    assert _warp_error(wrong, 1) > 2 * _warp_error(flipped, 1)


def test_docstring_examples():
    import doctest

    import plnet_plugin.data.sequence as module

    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
