"""Relative-pose errors on known rotations and translations."""

import math

import numpy as np
import pytest
import torch

from plnet_plugin import metrics
from plnet_plugin.metrics import relative_pose


def rotation(axis, degrees):
    """Rodrigues rotation matrix, float64 (3, 3)."""
    axis = torch.tensor(axis, dtype=torch.float64)
    axis = axis / axis.norm()
    angle = math.radians(degrees)
    k = torch.tensor([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]], dtype=torch.float64)
    return torch.eye(3, dtype=torch.float64) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def pose(R, t):
    T = torch.eye(4, dtype=torch.float64)
    T[:3, :3] = R
    T[:3, 3] = torch.tensor(t, dtype=torch.float64)
    return T


def test_identical_poses_have_zero_errors():
    T = pose(rotation([0.3, 1.0, -0.2], 12.0), [0.1, -0.05, 0.3])[None].repeat(3, 1, 1)
    e = metrics.pose_errors(T, T)
    assert torch.allclose(e["rot_deg"], torch.zeros(3, dtype=torch.float64), atol=1e-5)
    assert torch.allclose(e["t_deg"], torch.zeros(3, dtype=torch.float64), atol=1e-6)
    assert torch.allclose(e["t_cm"], torch.zeros(3, dtype=torch.float64), atol=1e-9)


def test_known_rotation_error_about_any_axis():
    R_gt = rotation([1.0, 2.0, 3.0], 20.0)
    T_gt = torch.stack([pose(R_gt, [0, 0, 1])] * 3)
    T_pred = torch.stack(
        [pose(R_gt @ rotation(axis, angle), [0, 0, 1]) for axis, angle in (([0, 0, 1], 5.0), ([1, -1, 0], 30.0), ([0, 1, 0], 180.0))]
    )
    e = metrics.pose_errors(T_gt, T_pred)
    torch.testing.assert_close(e["rot_deg"], torch.tensor([5.0, 30.0, 180.0], dtype=torch.float64))
    assert e["mean_rot_deg"] == pytest.approx(215.0 / 3)
    assert e["median_rot_deg"] == pytest.approx(30.0)


def test_translation_direction_and_scale_aligned_error():
    T_gt = pose(torch.eye(3), [1.0, 0.0, 0.0])
    T_pred = pose(torch.eye(3), [1.0, 1.0, 0.0])
    e = metrics.pose_errors(T_gt[None], T_pred[None])
    assert e["t_deg"].item() == pytest.approx(45.0)
    # a = (t_gt . t) / |t|^2 = 1 / 2; |t_gt - a t| = |(0.5, -0.5, 0)| m
    assert e["t_cm"].item() == pytest.approx(100 * math.sqrt(0.5))
    scaled = metrics.pose_errors(T_gt[None], pose(torch.eye(3), [5.0, 0.0, 0.0])[None])
    assert scaled["t_cm"].item() == pytest.approx(0.0, abs=1e-12)
    assert scaled["t_deg"].item() == pytest.approx(0.0, abs=1e-12)
    opposite = metrics.pose_errors(T_gt[None], pose(torch.eye(3), [-2.0, 0.0, 0.0])[None])
    assert opposite["t_deg"].item() == pytest.approx(180.0)
    assert opposite["t_cm"].item() == pytest.approx(0.0, abs=1e-12)  # a = -1/2 flips it back


def test_scale_is_applied_to_the_prediction_not_the_ground_truth():
    T_gt = pose(torch.eye(3), [0.0, 0.0, 0.1])
    T_pred = pose(torch.eye(3), [0.3, 0.0, 3.0])
    e = metrics.pose_errors(T_gt[None], T_pred[None])
    t_gt, t = np.array([0.0, 0.0, 0.1]), np.array([0.3, 0.0, 3.0])
    a = t_gt @ t / (t @ t)
    assert e["t_cm"].item() == pytest.approx(100 * np.linalg.norm(t_gt - a * t))
    swapped = metrics.pose_errors(T_pred[None], T_gt[None])
    assert swapped["t_cm"].item() != pytest.approx(e["t_cm"].item())


def test_relative_pose_maps_camera_one_points_into_camera_two():
    P1 = pose(rotation([0, 1, 0], 30.0), [1.0, 0.0, 2.0])
    P2 = pose(rotation([1, 0, 0], -10.0), [0.0, 0.5, 1.0])
    point_cam1 = torch.tensor([0.2, -0.1, 3.0, 1.0], dtype=torch.float64)
    world = P1 @ point_cam1
    expected_cam2 = torch.linalg.inv(P2) @ world
    torch.testing.assert_close(relative_pose(P1, P2)[0] @ point_cam1, expected_cam2)


def test_accepts_numpy_and_three_by_four_and_rejects_bad_shapes():
    T = np.eye(4)[None, :3].repeat(2, 0)
    e = metrics.pose_errors(T, T)
    assert e["rot_deg"].shape == (2,)
    with pytest.raises(ValueError, match="T_gt"):
        metrics.pose_errors(np.eye(3)[None], np.eye(3)[None])
    with pytest.raises(ValueError, match="same shape"):
        metrics.pose_errors(np.eye(4)[None].repeat(2, 0), np.eye(4)[None])
