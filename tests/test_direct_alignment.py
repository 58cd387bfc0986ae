"""Direct photometric alignment: it finds the motion between two rendered views of a known
surface, survives a bad first guess and NaN values where no pixel is in view, reports the pairs it
cannot solve, warps once per iteration, and the pose network learns its result."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from plnet_plugin.baseline import direct_alignment
from plnet_plugin.baseline.direct_alignment import motion_distillation, refine_motion
from plnet_plugin.baseline.view_synthesis import transformation_from_parameters
from plnet_plugin.geometry import pixel_rays
from plnet_plugin.metrics.pose import pose_errors

H, W = 48, 64
K = torch.tensor([[[52.0, 0.0, 31.5], [0.0, 52.0, 23.5], [0.0, 0.0, 1.0]]])
#: the slanted wall n . X = c, in target-camera coordinates
NORMAL, OFFSET = torch.tensor([-0.3, 0.1, 1.0]), 2.0


def texture(points: torch.Tensor) -> torch.Tensor:
    """Smooth grey texture painted on the wall, as a function of the 3-D point (..., 3)."""
    x, y = points[..., 0], points[..., 1]
    return 0.5 + 0.2 * torch.sin(9 * x) * torch.cos(7 * y) + 0.1 * torch.sin(13 * (x + 0.5 * y))


def render(T_target_to_camera: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Ray-trace the wall from the camera at T (X_cam = T X_target): image (1,3,H,W), depth (1,1,H,W)."""
    rays = pixel_rays(K, H, W)[0].reshape(3, -1)  # camera rays with z = 1
    R, t = T_target_to_camera[:3, :3], T_target_to_camera[:3, 3]
    origin, direction = -R.T @ t, R.T @ rays  # in target coordinates
    lam = (OFFSET - NORMAL @ origin) / (NORMAL @ direction)
    points = origin[:, None] + lam * direction
    image = texture(points.T).reshape(1, 1, H, W).expand(1, 3, H, W).contiguous()
    return image, lam.reshape(1, 1, H, W)


def motion(rotation_deg: tuple[float, float, float], translation: tuple[float, float, float]) -> torch.Tensor:
    axis = torch.tensor([rotation_deg]) * math.pi / 180
    return transformation_from_parameters(axis, torch.tensor([translation]))


TRUE = motion((0.6, -1.2, 0.4), (0.06, -0.02, 0.08))


def refine(target, source, depth, init, **options) -> torch.Tensor:
    """The refined motion (1, 4, 4) of one pair (B = S = 1), checking that the solve succeeded."""
    out = refine_motion(target, source[:, None], depth, init[:, None], K, **options)
    assert not out.failed.any()
    return out.motion[:, 0]


@pytest.fixture(scope="module")
def views():
    target, depth = render(torch.eye(4))
    source, _ = render(TRUE[0])
    return target, source, depth


@pytest.mark.parametrize("start", ["identity", "far guess"])
def test_recovers_the_motion_between_two_renders_of_a_slanted_textured_wall(views, start):
    """From no motion, or from a guess ten times too far, the refined motion is the rendered one
    (1.4 degrees, 10 cm) to within 0.2 degrees and 10 % of the translation's length (the far guess
    is dropped for the identity, which has the lower residual). What is left is the bias of
    bilinear sampling and of the blur on this texture: started at the true motion, the method
    settles 0.1 degrees from it."""
    target, source, depth = views
    init = torch.eye(4)[None] if start == "identity" else motion((5.0, 3.0, -4.0), (-0.6, 0.4, 0.7))
    refined = refine(target, source, depth, init)
    errors = pose_errors(TRUE, refined)
    assert errors["mean_rot_deg"] < 0.2, errors
    assert (refined[0, :3, 3] - TRUE[0, :3, 3]).norm() < 0.1 * TRUE[0, :3, 3].norm(), refined[0, :3, 3]
    before = pose_errors(TRUE, init)
    assert before["mean_rot_deg"] > 1.0


def test_coarse_to_fine_and_iterations_matter(views):
    """One iteration on the finest level alone stops short of the motion that three levels reach,
    and zero iterations return the first guess untouched."""
    target, source, depth = views
    init = torch.eye(4)[None]
    full = refine(target, source, depth, init)
    short = refine(target, source, depth, init, levels=(1,), iterations=1)
    assert (short - TRUE).abs().max() > 3 * (full - TRUE).abs().max()
    assert torch.equal(refine(target, source, depth, init, iterations=0), init)


def test_batched_pairs_are_refined_independently(views):
    """A batch of two pairs (the wall pair and the same target against itself) gives each its own
    motion: the rendered one and the identity."""
    target, source, depth = views
    both = refine_motion(torch.cat([target, target]), torch.stack([source, target]), torch.cat([depth, depth]),
                         torch.eye(4).expand(2, 1, 4, 4), K.expand(2, 3, 3)).motion[:, 0]
    assert pose_errors(TRUE, both[:1])["mean_rot_deg"] < 0.2
    assert (both[1] - torch.eye(4)).abs().max() < 1e-4


def test_nan_at_pixels_out_of_the_solve_does_not_poison_it(views):
    """NaN depth, and a NaN target pixel where the depth is 0, take those pixels out of the solve
    (0 x NaN is NaN: a mask multiplied in would turn the normal equations into NaN and stop every
    step); the motion is the one found without them."""
    target, source, depth = views
    target, depth = target.clone(), depth.clone()
    depth[..., 10, 20] = float("nan")
    depth[..., 30, 40] = 0.0
    target[..., 30, 40] = float("nan")
    out = refine_motion(target, source[:, None], depth, torch.eye(4)[None, None], K)
    assert not out.failed.any() and out.accepted[0, 0] > 5
    assert pose_errors(TRUE, out.motion[:, 0])["mean_rot_deg"] < 0.2


def test_a_pair_that_cannot_be_solved_is_reported_and_keeps_its_motion(views):
    """A pair whose target has no depth anywhere has no pixel in view: it is flagged failed, accepts
    no step and keeps its starting motion (the identity, which ties with the guess at the coarsest
    level), while the other pair of the batch is solved."""
    target, source, depth = views
    init = motion((0.2, 0.0, 0.0), (0.0, 0.0, 0.0))
    out = refine_motion(torch.cat([target, target]), torch.stack([source, source]),
                        torch.cat([depth, torch.zeros_like(depth)]), init.expand(2, 1, 4, 4), K.expand(2, 3, 3))
    assert out.failed.tolist() == [[False], [True]] and out.accepted[1, 0] == 0
    assert pose_errors(TRUE, out.motion[:1, 0])["mean_rot_deg"] < 0.2
    assert torch.equal(out.motion[1, 0], torch.eye(4))


def test_one_warp_per_iteration(views, monkeypatch):
    """The analytic Jacobian needs no warp of its own: each iteration samples the source once (the
    step's warp is the next linearisation), plus one warp per level and the identity's at the
    coarsest."""
    calls = []
    real = F.grid_sample
    monkeypatch.setattr(direct_alignment.F, "grid_sample", lambda *a, **k: calls.append(a[0].shape[0]) or real(*a, **k))
    target, source, depth = views
    refine(target, source, depth, torch.eye(4)[None], levels=(4, 2, 1), iterations=5)
    assert len(calls) == 3 * (5 + 1) + 1 and set(calls) == {1}


def test_refine_motion_refines_every_source_and_the_pose_network_learns_the_result(views):
    """refine_motion refines (B, S) motions at once and returns them detached; L_pose pulls the
    pose network's motion towards them (its gradient is nonzero and vanishes at the target)."""
    target, source, depth = views
    guess = torch.eye(4).repeat(1, 2, 1, 1)  # (B=1, S=2, 4, 4)
    sources = torch.stack([source, target], dim=1)
    out = refine_motion(target, sources, depth, guess, K, iterations=5)
    refined = out.motion
    assert not refined.requires_grad and refined.shape == (1, 2, 4, 4) and out.accepted.shape == (1, 2)
    assert pose_errors(TRUE, refined[:, 0])["mean_rot_deg"] < 0.2
    assert (refined[0, 1] - torch.eye(4)).abs().max() < 1e-4
    predicted = guess.clone().requires_grad_(True)
    loss = motion_distillation(predicted, refined, translation_scale=0.1)
    loss.backward()
    assert loss > 0 and predicted.grad[0, 0, :3, 3].abs().sum() > 0
    assert float(motion_distillation(refined, refined, 0.1)) == 0.0
    # by hand: identity against (TRUE, identity); the means run over both sources
    target_motions = torch.stack([TRUE[0], torch.eye(4)])[None]
    rotation = (TRUE[0, :3, :3] - torch.eye(3)).abs().sum() / 18 / 0.01
    translation = TRUE[0, :3, 3].abs().sum() / 6 / 0.1
    assert torch.isclose(motion_distillation(guess, target_motions, 0.1), rotation + translation)


def test_bad_arguments_are_named():
    image = torch.rand(1, 3, 8, 8)
    motions = torch.eye(4)[None, None]
    with pytest.raises(ValueError, match="expected target"):
        refine_motion(image, image[:, None], torch.ones(1, 1, 4, 4), motions, K)
    with pytest.raises(ValueError, match="expected target"):
        refine_motion(image, image, torch.ones(1, 1, 8, 8), motions, K)
    with pytest.raises(ValueError, match="iterations"):
        refine_motion(image, image[:, None], torch.ones(1, 1, 8, 8), motions, K, iterations=-1)
    with pytest.raises(ValueError, match="blur_sigma"):
        refine_motion(image, image[:, None], torch.ones(1, 1, 8, 8), motions, K, blur_sigma=-1.0)
