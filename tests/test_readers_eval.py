"""Test-set readers on tiny fixtures in each real layout."""

import cv2
import numpy as np
import pytest
import torch

from plnet_plugin.data import NYUDepthV2Mat, NYUDepthV2Test, ScanNetDepthTest, ScanNetPoseTest
from plnet_plugin.data.nyu_test import read_test_indices

H, W = 480, 640


def nyu_frames(count, seed=0):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (count, H, W, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 9.0, (count, H, W)).astype(np.float32)
    depth[:, :5] = 0.0
    return rgb, depth


def write_rgb(path, rgb):
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


@pytest.fixture
def nyu2_test(tmp_path):
    rgb, depth = nyu_frames(3)
    folder = tmp_path / "nyu2_test"
    folder.mkdir()
    for i in range(3):
        write_rgb(folder / f"{i:05d}_colors.png", rgb[i])
        assert cv2.imwrite(str(folder / f"{i:05d}_depth.png"), np.round(depth[i] * 1000).astype(np.uint16))
    return tmp_path, rgb, np.round(depth * 1000) / 1000


def test_nyu2_test_plnet_protocol(nyu2_test):
    root, rgb, depth = nyu2_test
    ds = NYUDepthV2Test(root)
    assert len(ds) == 3
    s = ds[1]
    assert s["color"].shape == (1, 3, 448, 608) and s["depth_gt"].shape == (1, 448, 608)
    assert s["name"] == "00001"
    # the 16-px border crop: output pixel (r, c) is raw pixel (r + 16, c + 16)
    assert s["color"][0, :, 10, 20].mul(255).round().to(torch.uint8).tolist() == rgb[1, 26, 36].tolist()
    assert s["depth_gt"][0, 10, 20].item() == pytest.approx(depth[1, 26, 36], abs=1e-6)
    torch.testing.assert_close(s["K"][:2, 2], torch.tensor([325.5824 - 16, 253.7362 - 16]))
    mask = s["eval_mask"][0]
    # Eigen rows 44:471 end below the border crop (raw rows 16:464): 420 rows remain, 28:448
    assert mask.sum().item() == (464 - 44) * (601 - 40)
    assert mask[28, 24] and not mask[27, 24] and not mask[28, 23] and mask[447, 584] and not mask[447, 585]


def test_nyu2_test_p2net_protocol_and_folder_root(nyu2_test):
    root, rgb, depth = nyu2_test
    s = NYUDepthV2Test(root / "nyu2_test", protocol="p2net")[0]
    assert s["color"].shape == (1, 3, 427, 561) and bool(s["eval_mask"].all())
    assert s["depth_gt"][0, 0, 0].item() == pytest.approx(depth[0, 44, 40], abs=1e-6)
    torch.testing.assert_close(s["K"][:2, 2], torch.tensor([325.5824 - 40, 253.7362 - 44]))
    with pytest.raises(ValueError, match="protocol"):
        NYUDepthV2Test(root, protocol="eigen")


def test_nyu_labeled_mat_in_official_orientation(tmp_path):
    h5py = pytest.importorskip("h5py")
    scipy_io = pytest.importorskip("scipy.io")
    rgb, depth = nyu_frames(5, seed=1)
    with h5py.File(tmp_path / "labeled.mat", "w") as handle:
        handle["images"] = rgb.transpose(0, 3, 2, 1)  # MATLAB (H, W, 3, N) as HDF5 sees it: (N, 3, W, H)
        handle["depths"] = depth.transpose(0, 2, 1)  # (N, W, H)
    scipy_io.savemat(tmp_path / "splits.mat", {"testNdxs": np.array([[2], [4]]), "trainNdxs": np.array([[1], [3], [5]])})
    assert read_test_indices(tmp_path / "splits.mat").tolist() == [1, 3]
    ds = NYUDepthV2Mat(tmp_path / "labeled.mat", tmp_path / "splits.mat")
    assert len(ds) == 2
    s = ds[1]
    assert s["name"] == "00003"
    assert s["color"].shape == (1, 3, 448, 608)
    assert s["color"][0, :, 100, 7].mul(255).round().to(torch.uint8).tolist() == rgb[3, 116, 23].tolist()
    assert s["depth_gt"][0, 100, 7].item() == pytest.approx(depth[3, 116, 23])
    with pytest.raises(ValueError, match="splits_path"):
        NYUDepthV2Mat(tmp_path / "labeled.mat")


def test_scannet_depth_flat_files_scale_intrinsics(tmp_path):
    rng = np.random.default_rng(2)
    for scene, idx in (("scene0707_00", "000010"), ("scene0710_00", "000250")):
        write_rgb(tmp_path / f"{scene}_color_{idx}.jpg", rng.integers(0, 256, (484, 648, 3), dtype=np.uint8))
        depth = rng.integers(0, 6000, (240, 320)).astype(np.uint16)
        assert cv2.imwrite(str(tmp_path / f"{scene}_depth_{idx}.png"), depth)
    (tmp_path / "notes.txt").write_text("ignored")
    ds = ScanNetDepthTest(tmp_path)
    assert len(ds) == 2
    s = ds[1]
    assert s["name"] == "scene0710_00_000250"
    assert s["color"].shape == (1, 3, 484, 648) and s["depth_gt"].shape == (1, 240, 320)
    torch.testing.assert_close(s["K"], torch.tensor([[1161.75 / 2, 0, 658.042 / 2], [0, 1169.11 / 2, 486.467 / 2], [0, 0, 1]]))
    assert float(s["depth_gt"].max()) < 6.0


def test_scannet_pose_pairs_give_relative_pose(tmp_path):
    rng = np.random.default_rng(3)
    poses = {}
    for frame in ("0", "20"):
        angle = 0.3 if frame == "20" else 0.0
        pose = np.eye(4)
        pose[:3, :3] = cv2.Rodrigues(np.array([0.0, angle, 0.1]))[0]
        pose[:3, 3] = rng.uniform(-1, 1, 3)
        poses[frame] = pose
        (tmp_path / "scene0001_00" / "pose").mkdir(parents=True, exist_ok=True)
        (tmp_path / "scene0001_00" / "color").mkdir(exist_ok=True)
        np.savetxt(tmp_path / "scene0001_00" / "pose" / f"{frame}.txt", pose)
        write_rgb(tmp_path / "scene0001_00" / "color" / f"{frame}.jpg", rng.integers(0, 256, (48, 64, 3), dtype=np.uint8))
    (tmp_path / "pairs.txt").write_text("scene0001_00 0 20\n\n")
    s = ScanNetPoseTest(tmp_path)[0]
    assert s["color"].shape == (2, 3, 48, 64)
    point_cam1 = np.array([0.1, 0.2, 2.0, 1.0])
    expected = np.linalg.inv(poses["20"]) @ poses["0"] @ point_cam1
    np.testing.assert_allclose(s["pose_gt"].numpy() @ point_cam1, expected, atol=1e-12)
    torch.testing.assert_close(s["K"][0, 0], torch.tensor(1161.75 * 64 / 1296))
    (tmp_path / "pairs.txt").write_text("scene0001_00 0\n")
    with pytest.raises(ValueError, match="line 1"):
        ScanNetPoseTest(tmp_path)
