"""The synthetic dataset on disk, its statistics, the camera trajectory and the ``plnet synth`` CLI."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from plnet_plugin.cli import main as plnet_main
from plnet_plugin.data import SyntheticScene, write_synthetic_dataset
from plnet_plugin.data.synthetic import TEST_SEED_OFFSET, scene_seed
from plnet_plugin.data.synthetic.scene import _distance_to_box


def tree_hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*"))
            if p.is_file()}


def test_layout_round_trips_render(tmp_path):
    (directory,) = write_synthetic_dataset(tmp_path, "train", scenes=1, frames=3, height=30, width=40, seed=5,
                                           progress=False)
    assert directory == tmp_path / "train" / "scene_0000"
    scene = SyntheticScene(seed=scene_seed("train", 5, 0), height=30, width=40, num_frames=3, supersample=3)
    f = scene.render(2)
    depth = cv2.imread(str(directory / "depth" / "000002.png"), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16 and depth.shape == (30, 40)
    np.testing.assert_array_equal(depth, np.round(f["depth"].numpy().astype(np.float64) * 1000).astype(np.uint16))
    planes = cv2.imread(str(directory / "planes" / "000002.png"), cv2.IMREAD_UNCHANGED)
    assert planes.dtype == np.uint16
    np.testing.assert_array_equal(planes, f["planes"].numpy())
    rgb = cv2.imread(str(directory / "rgb" / "000002.png"))[..., ::-1]
    np.testing.assert_array_equal(rgb, f["rgb"].numpy())
    fx, fy, cx, cy, w, h = (float(x) for x in (directory / "intrinsics.txt").read_text().split())
    np.testing.assert_allclose([fx, fy, cx, cy], f["K"][[0, 1, 0, 1], [0, 1, 2, 2]].numpy(), rtol=1e-9)
    assert (w, h) == (40, 30)
    poses = np.loadtxt(directory / "poses.txt")
    assert poses.shape == (3, 12)
    np.testing.assert_allclose(poses[2].reshape(3, 4), f["pose"][:3].numpy(), atol=1e-9)
    lines = json.loads((directory / "lines" / "000002.json").read_text())
    assert lines == {"segments": f["lines"]}


def test_same_arguments_give_byte_identical_files(tmp_path):
    """Two runs give the same bytes, whether the scenes are rendered in this process or in two workers."""
    for run, workers in (("a", 1), ("b", 2)):
        write_synthetic_dataset(tmp_path / run, "test", scenes=2, frames=2, height=24, width=32, seed=3,
                                progress=False, workers=workers)
    a, b = tree_hashes(tmp_path / "a"), tree_hashes(tmp_path / "b")
    assert len(a) == 2 * (4 * 2 + 3) and a == b
    write_synthetic_dataset(tmp_path / "c", "test", scenes=1, frames=2, height=24, width=32, seed=4, progress=False)
    c = tree_hashes(tmp_path / "c")
    assert c["test/scene_0000/rgb/000000.png"] != a["test/scene_0000/rgb/000000.png"]


def test_supersample_is_recorded_and_changes_colour_only(tmp_path):
    """The default 3 x 3 rays per pixel and one ray per pixel write the same depth, planes and
    lines; the colours differ, and scene.json says which was used (so changing it re-renders)."""
    kwargs = {"scenes": 1, "frames": 2, "height": 24, "width": 32, "seed": 3, "progress": False}
    (box,) = write_synthetic_dataset(tmp_path / "box", "test", **kwargs)
    (point,) = write_synthetic_dataset(tmp_path / "point", "test", **kwargs, supersample=1)
    assert json.loads((box / "scene.json").read_text())["supersample"] == 3
    assert json.loads((point / "scene.json").read_text())["supersample"] == 1
    a, b = tree_hashes(tmp_path / "box"), tree_hashes(tmp_path / "point")
    differ = {name for name in a if a[name] != b[name]}
    assert differ == {"test/scene_0000/rgb/000000.png", "test/scene_0000/rgb/000001.png", "test/scene_0000/scene.json"}


def test_complete_scenes_are_kept_unless_overwrite(tmp_path):
    kwargs = {"scenes": 1, "frames": 2, "height": 12, "width": 16, "seed": 0, "progress": False}
    (directory,) = write_synthetic_dataset(tmp_path, "train", **kwargs)
    stamp = (directory / "rgb" / "000000.png").stat().st_mtime_ns
    (directory / "rgb" / "000001.png").write_bytes(b"")
    write_synthetic_dataset(tmp_path, "train", **kwargs)
    assert (directory / "rgb" / "000001.png").stat().st_size == 0
    write_synthetic_dataset(tmp_path, "train", **kwargs, overwrite=True)
    assert (directory / "rgb" / "000001.png").stat().st_size > 0
    assert (directory / "rgb" / "000000.png").stat().st_mtime_ns >= stamp


def test_rerender_drops_stale_prior_cache(tmp_path):
    kwargs = {"scenes": 1, "frames": 2, "height": 12, "width": 16, "seed": 0, "progress": False}
    (directory,) = write_synthetic_dataset(tmp_path, "train", **kwargs)
    stale = directory / "priors" / "000000_seg.png"
    stale.parent.mkdir()
    stale.write_bytes(b"labels of the previous images")
    write_synthetic_dataset(tmp_path, "train", **kwargs)  # complete scene: nothing re-rendered
    assert stale.exists()
    write_synthetic_dataset(tmp_path, "train", **kwargs, overwrite=True)
    assert not stale.exists()


def test_writer_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="split"):
        write_synthetic_dataset(tmp_path, "val", scenes=1, frames=1, progress=False)
    with pytest.raises(ValueError, match="frames"):
        write_synthetic_dataset(tmp_path, "train", scenes=1, frames=0, progress=False)
    with pytest.raises(ValueError, match="seed"):
        write_synthetic_dataset(tmp_path, "train", scenes=1, frames=1, seed=TEST_SEED_OFFSET, progress=False)
    with pytest.raises(ValueError, match="workers"):
        write_synthetic_dataset(tmp_path, "train", scenes=1, frames=1, progress=False, workers=0)


def test_cli_writes_train_and_disjoint_test_split(tmp_path, capsys):
    common = ["--out", str(tmp_path), "--scenes", "1", "--frames", "2", "--height", "24", "--width", "32",
              "--no-progress"]
    assert plnet_main(["synth", *common]) == 0
    assert plnet_main(["synth", *common, "--split", "test", "--preview", str(tmp_path / "sheet.png")]) == 0
    assert "1 scene(s) x 2 frames at 24x32; 0 scene(s) kept (complete with these settings), 1 rendered" in (
        capsys.readouterr().out)
    train = json.loads((tmp_path / "train" / "scene_0000" / "scene.json").read_text())
    test = json.loads((tmp_path / "test" / "scene_0000" / "scene.json").read_text())
    assert train["seed"] == 0 and test["seed"] == TEST_SEED_OFFSET
    a = (tmp_path / "train" / "scene_0000" / "rgb" / "000000.png").read_bytes()
    b = (tmp_path / "test" / "scene_0000" / "rgb" / "000000.png").read_bytes()
    assert a != b
    sheet = cv2.imread(str(tmp_path / "sheet.png"))
    assert sheet.shape == (2 * 24, 4 * 32, 3)


def test_cli_refuses_a_set_of_other_settings_and_says_what_it_kept(tmp_path, capsys):
    common = ["--out", str(tmp_path), "--scenes", "2", "--frames", "2", "--height", "12", "--width", "16",
              "--no-progress"]
    assert plnet_main(["synth", *common]) == 0
    before = tree_hashes(tmp_path)
    capsys.readouterr()
    for change in (["--frames", "3"], ["--height", "16"], ["--seed", "1"], ["--scenes", "1"]):
        assert plnet_main(["synth", *common, *change]) == 2, change
        error = capsys.readouterr().err
        assert error.startswith("plnet synth: error: ") and "--overwrite" in error and error.count("\n") == 1
    assert tree_hashes(tmp_path) == before  # nothing touched
    assert plnet_main(["synth", *common]) == 0
    assert "2 scene(s) kept (complete with these settings), 0 rendered" in capsys.readouterr().out
    assert plnet_main(["synth", *common, "--scenes", "1", "--frames", "3", "--overwrite"]) == 0
    assert "0 scene(s) kept (complete with these settings), 1 rendered" in capsys.readouterr().out
    assert sorted(p.name for p in (tmp_path / "train").iterdir()) == ["scene_0000"]
    assert json.loads((tmp_path / "train" / "scene_0000" / "scene.json").read_text())["frames"] == 3


def test_mismatch_names_the_differing_setting(tmp_path):
    from plnet_plugin.data.synthetic import DatasetMismatchError

    kwargs = {"scenes": 1, "frames": 2, "height": 12, "width": 16, "progress": False}
    write_synthetic_dataset(tmp_path, "train", **kwargs)
    with pytest.raises(DatasetMismatchError, match=r"frames 2 \(asked 3\)"):
        write_synthetic_dataset(tmp_path, "train", **{**kwargs, "frames": 3})


def test_interrupted_render_resumes_at_its_last_frame(tmp_path):
    """A render killed after frame 2 of 5 leaves no scene folder; the next call continues at frame 2
    (redone: a kill may have cut it) and gives the bytes of an uninterrupted render."""
    from plnet_plugin.data.synthetic import plan_synthetic_dataset
    from plnet_plugin.data.synthetic.writer import write_scene

    kwargs = {"scenes": 1, "frames": 5, "height": 12, "width": 16, "seed": 2}
    (plan,) = plan_synthetic_dataset(tmp_path / "cut", "train", **kwargs)
    rendered = []

    def stop_after_three(count):
        rendered.append(count)
        if len(rendered) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_scene(plan.directory, plan.meta, stop_after_three)
    assert not plan.directory.exists()  # readers never see a partial scene
    (resumed,) = plan_synthetic_dataset(tmp_path / "cut", "train", **kwargs)
    assert (resumed.action, resumed.done) == ("resume", 2)
    first = (tmp_path / "cut" / "train" / ".scene_0000.partial" / "rgb" / "000000.png").stat().st_mtime_ns
    assert write_scene(plan.directory, plan.meta) == 3  # frames 2, 3, 4
    assert (plan.directory / "rgb" / "000000.png").stat().st_mtime_ns == first
    write_synthetic_dataset(tmp_path / "whole", "train", **kwargs, progress=False)
    assert tree_hashes(tmp_path / "cut") == tree_hashes(tmp_path / "whole")
    assert sorted(p.name for p in (tmp_path / "cut" / "train").iterdir()) == ["scene_0000"]


@pytest.fixture(scope="module")
def scenes() -> list[SyntheticScene]:
    return [SyntheticScene(seed=s, height=60, width=80, num_frames=300) for s in range(6)]


def test_camera_baseline_suits_self_supervision(scenes):
    """Walking at 0.3-0.5 m/s at 30 fps: about 1.4 cm per frame, 4 cm at the recommended offset k = 3."""
    for k, (lo, hi) in {1: (0.008, 0.02), 3: (0.025, 0.06)}.items():
        moves = np.concatenate([np.linalg.norm(s.poses[k:, :3, 3] - s.poses[:-k, :3, 3], axis=1) for s in scenes])
        assert lo < np.median(moves) < hi
        assert moves.min() > 0.3 * lo
    rel = torch.cat([s.poses[:-1, :3, :3].transpose(1, 2) @ s.poses[1:, :3, :3] for s in scenes])
    angle = torch.rad2deg(torch.arccos(((rel.diagonal(dim1=1, dim2=2).sum(1) - 1) / 2).clamp(-1, 1)))
    assert angle.max() < 4.0 and angle.median() > 0.1


def test_camera_stays_clear_of_walls_and_objects(scenes):
    for s in scenes:
        L = s.layout
        pos = s.poses[:, :3, 3].numpy()
        assert (pos[:, :2] > 0.6).all() and (pos[:, :2] < L.room[:2] - 0.6).all()
        assert ((pos[:, 2] > 1.15) & (pos[:, 2] < 1.85)).all()
        for c, h, y in zip(L.box_center, L.box_half, L.box_yaw):
            assert _distance_to_box(pos[:, :2], c, h, y).min() > 0.4


def test_low_texture_share_is_large_but_not_total():
    """Most pixels lie on near-uniform paint (the hard case for photometric losses), not all.

    The share grows with resolution (0.67 at 240x320 for seeds 0-3, see benchmarks/bench_render.py)."""
    shares = []
    for seed in range(4):
        s = SyntheticScene(seed=seed, height=120, width=160, num_frames=300)
        for index in (0, 150, 299):
            grey = cv2.cvtColor(s.render(index)["rgb"].numpy(), cv2.COLOR_RGB2GRAY).astype(np.float32) / 255
            grad = np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0) / 8, cv2.Sobel(grey, cv2.CV_32F, 0, 1) / 8)
            shares.append((cv2.dilate(grad, np.ones((5, 5))) < 0.01).mean())
    shares = np.array(shares)
    assert 0.35 < shares.mean() < 0.85
    assert shares.max() < 0.99 and shares.min() < 0.6


def test_scene_contents_follow_issue_ranges(scenes):
    for s in scenes:
        L = s.layout
        assert 3.0 <= L.room[0] <= 8.0 and 3.0 <= L.room[1] <= 8.0 and 2.4 <= L.room[2] <= 3.2
        assert len(L.sph_center) + len(L.cyl_base) <= 3
        assert len(L.box_center) >= 1 and len(L.deco_host) >= 1
        assert (L.box_center[:, 2] - L.box_half[:, 2] >= -1e-9).all()  # everything stands on the floor or a table


def test_sensor_noise_is_seeded_and_optional():
    clean = SyntheticScene(seed=0, height=24, width=32, num_frames=2).render(1)["rgb"]
    noisy = [SyntheticScene(seed=0, height=24, width=32, num_frames=2, noise_std=0.02).render(1)["rgb"] for _ in range(2)]
    assert torch.equal(noisy[0], noisy[1]) and not torch.equal(noisy[0], clean)
    assert (noisy[0].float() - clean.float()).abs().mean() < 10
