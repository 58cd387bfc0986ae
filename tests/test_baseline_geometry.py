"""View synthesis and pose composition: known motions must give known warps."""

from __future__ import annotations

import math

import pytest
import torch

from plnet_plugin.baseline.model import DepthModel, SfMModel
from plnet_plugin.baseline.pose import PoseNet
from plnet_plugin.baseline.view_synthesis import (
    compose,
    invert_transform,
    project,
    transformation_from_parameters,
    warp_source,
)
from plnet_plugin.geometry import backproject, pixel_rays

K = torch.tensor([[[20.0, 0.0, 7.5], [0.0, 20.0, 5.5], [0.0, 0.0, 1.0]]], dtype=torch.float64)


def random_transform(n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return transformation_from_parameters(
        torch.randn(n, 3, generator=g, dtype=torch.float64), torch.randn(n, 3, generator=g, dtype=torch.float64)
    )


def test_transform_is_a_rotation_about_its_axis_and_invert_is_exact():
    T = transformation_from_parameters(torch.tensor([[0.0, 0.0, math.pi / 2]]), torch.tensor([[1.0, 2.0, 3.0]]))
    point = torch.tensor([1.0, 0.0, 0.0, 1.0])
    torch.testing.assert_close(T[0] @ point, torch.tensor([1.0, 3.0, 3.0, 1.0]), atol=1e-6, rtol=0)
    A = random_transform(4, 0)
    g = torch.Generator().manual_seed(0)
    aa, t = torch.randn(4, 3, generator=g, dtype=torch.float64), torch.randn(4, 3, generator=g, dtype=torch.float64)
    inverse = transformation_from_parameters(aa, t, invert=True)
    torch.testing.assert_close(inverse @ A, torch.eye(4, dtype=torch.float64).expand(4, 4, 4), atol=1e-12, rtol=0)
    torch.testing.assert_close(invert_transform(A), inverse, atol=1e-12, rtol=0)


def test_compose_chains_right_to_left():
    T01, T12 = random_transform(3, 1), random_transform(3, 2)
    X0 = torch.randn(3, 4, 1, dtype=torch.float64)
    X0[:, 3] = 1
    torch.testing.assert_close(compose(T01, T12) @ X0, T12 @ (T01 @ X0))
    assert not torch.allclose(compose(T01, T12), compose(T12, T01))


def test_warp_with_identity_pose_returns_the_source():
    img = torch.rand(2, 3, 12, 16, dtype=torch.float64)
    warped, pixels = warp_source(img, torch.rand(2, 1, 12, 16, dtype=torch.float64) + 1, torch.eye(4, dtype=torch.float64).expand(2, 4, 4), K.expand(2, 3, 3))
    torch.testing.assert_close(warped, img)
    assert torch.allclose(pixels[:, 0, 3, 5], torch.tensor(5.0, dtype=torch.float64))


def test_sideways_motion_over_a_wall_shifts_the_image_by_f_t_over_z():
    # camera moves +x by 0.5 m in front of a wall at 5 m: source pixel = target pixel - f * t / Z = -2 px
    H, W, Z, tx = 12, 16, 5.0, 0.5
    T = torch.eye(4, dtype=torch.float64)[None].clone()
    T[0, 0, 3] = -tx  # X_source = X_target - t
    source = torch.arange(W, dtype=torch.float64).view(1, 1, 1, W).expand(1, 3, H, W).contiguous()
    warped, pixels = warp_source(source, torch.full((1, 1, H, W), Z, dtype=torch.float64), T, K)
    shift = float(K[0, 0, 0]) * tx / Z
    torch.testing.assert_close(pixels[0, 0] - torch.arange(W, dtype=torch.float64), torch.full((H, W), -float(shift), dtype=torch.float64))
    torch.testing.assert_close(warped[0, 0, :, 4:], source[0, 0, :, 4:] - shift)
    assert torch.all(warped[0, 0, :, :2] == 0)  # border padding: outside samples clamp to column 0


def test_projection_inverts_backprojection():
    depth = torch.rand(1, 1, 12, 16, dtype=torch.float64) * 4 + 1
    rays = pixel_rays(K, 12, 16)
    pixels = project(backproject(depth, rays), K)
    v, u = torch.meshgrid(torch.arange(12.0, dtype=torch.float64), torch.arange(16.0, dtype=torch.float64), indexing="ij")
    torch.testing.assert_close(pixels[0], torch.stack([u, v]))


def test_five_frame_poses_chain_through_the_middle_frames():
    """T_{0->2k} must be T_{k->2k} T_{0->k} (the reference code reverses the order)."""

    class Scripted(PoseNet):
        """Pose 'network' returning a fixed motion per (earlier, later) frame pair."""

        def __init__(self, motions):
            super().__init__(18)
            self.motions = motions

        def forward(self, earlier, later):
            key = (int(earlier[0, 0, 0, 0]), int(later[0, 0, 0, 0]))
            return self.motions[key]

    frames = {o: torch.full((1, 3, 64, 64), float(o)) for o in (-2, -1, 0, 1, 2)}
    motions = {(a, b): random_transform(1, 10 + 5 * a + b).float() for a in range(-2, 3) for b in range(-2, 3) if a < b}
    model = SfMModel(DepthModel(64, 64), Scripted(motions))
    color = torch.stack([frames[o] for o in (0, -2, -1, 1, 2)], dim=1)
    _, poses = model(color, K.float(), [-2, -1, 1, 2])
    T_0_1, T_1_2 = motions[(0, 1)], motions[(1, 2)]
    T_m1_0, T_m2_m1 = motions[(-1, 0)], motions[(-2, -1)]
    torch.testing.assert_close(poses[:, 2], T_0_1)
    torch.testing.assert_close(poses[:, 3], T_1_2 @ T_0_1)
    torch.testing.assert_close(poses[:, 1], invert_transform(T_m1_0), atol=1e-5, rtol=1e-5)
    assert not torch.allclose(poses[:, 3], T_0_1 @ T_1_2, atol=1e-3)
    T_0_m1, T_m1_m2 = invert_transform(T_m1_0), invert_transform(T_m2_m1)
    torch.testing.assert_close(poses[:, 0], T_m1_m2 @ T_0_m1, atol=1e-5, rtol=1e-5)


def test_warp_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="same grid"):
        warp_source(torch.rand(1, 3, 8, 8), torch.rand(1, 1, 8, 9), torch.eye(4)[None], K.float())
