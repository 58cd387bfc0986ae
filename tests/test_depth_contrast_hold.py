"""hold_depth_contrast: L_pc and L_lc keep their value and lose only the gradient that squeezes depth."""

import pytest
import torch

import plnet_plugin as pp
from plnet_plugin.losses.point_sets import hold_depth_contrast
from plnet_plugin.objective import PLNetPriors, PriorWeights

H, W = 24, 32
K = torch.tensor([[[30.0, 0, 15.5], [0, 30.0, 11.5], [0, 0, 1]]])


def bumpy_room(contrast: torch.Tensor) -> torch.Tensor:
    """Depth of a tilted plane with a bump, its log depth scaled by ``contrast`` about its mean."""
    rays = pp.pixel_rays(K, H, W)
    normal = torch.tensor([0.2, -0.3, 1.0])
    depth = 3.0 / (rays * (normal / normal.norm()).view(1, 3, 1, 1)).sum(1, keepdim=True)
    y, x = torch.meshgrid(torch.linspace(-1, 1, H), torch.linspace(-1, 1, W), indexing="ij")
    log_depth = (depth * (1 + 0.2 * torch.exp(-4 * (x**2 + y**2)))).log()
    mean = log_depth.mean()
    return (mean + contrast * (log_depth - mean)).exp(), rays


def labels() -> tuple[torch.Tensor, torch.Tensor]:
    planes = torch.ones(1, H, W, dtype=torch.long)
    lines = torch.zeros(1, H, W, dtype=torch.long)
    lines[:, 8, 2:30] = 1
    lines[:, 3:20, 12] = 2
    return planes, lines


@pytest.mark.parametrize("loss, which", [(pp.plane_consistency, 0), (pp.line_consistency, 1)])
def test_the_value_stays_and_squeezing_the_depth_contrast_no_longer_lowers_it(loss, which):
    """On a non-planar depth both terms fall when the log depth is squeezed towards its mean (the
    paper's form: a flat map is a minimum); held, that derivative is 0, the value the same."""
    label = labels()[which]
    values, slopes = {}, {}
    for hold in (False, True):
        contrast = torch.ones((), requires_grad=True)
        depth, rays = bumpy_room(contrast)
        value = loss(pp.backproject(depth, rays), label, generator=torch.Generator().manual_seed(0),
                     hold_contrast=hold)
        values[hold], (slopes[hold],) = float(value.detach()), torch.autograd.grad(value, contrast)
    assert values[True] == pytest.approx(values[False], rel=1e-5)
    assert slopes[False] > 0                       # squeezing (contrast < 1) lowers the paper's term
    assert abs(float(slopes[True])) < 1e-6 * abs(float(slopes[False])) + 1e-9


def test_held_terms_still_flatten_the_bump():
    """Held, L_pc and L_lc still fall as the bump on the plane shrinks: they keep the gradient that
    reshapes the depth, and lose only the one along its contrast."""
    rays = pp.pixel_rays(K, H, W)
    normal = torch.tensor([0.2, -0.3, 1.0])
    plane = 3.0 / (rays * (normal / normal.norm()).view(1, 3, 1, 1)).sum(1, keepdim=True)
    y, x = torch.meshgrid(torch.linspace(-1, 1, H), torch.linspace(-1, 1, W), indexing="ij")
    for loss, label in zip((pp.plane_consistency, pp.line_consistency), labels()):
        bump = torch.tensor(0.2, requires_grad=True)
        depth = plane * (1 + bump * torch.exp(-4 * (x**2 + y**2)))
        value = loss(pp.backproject(depth, rays), label, generator=torch.Generator().manual_seed(0), hold_contrast=True)
        (slope,) = torch.autograd.grad(value, bump)
        assert float(slope) > 0, loss.__name__


def test_hold_depth_contrast_is_the_identity_in_value_on_any_points():
    points = pp.backproject(torch.rand(2, 1, 5, 6) * 4 + 0.5, pp.pixel_rays(K.expand(2, 3, 3), 5, 6))
    assert torch.allclose(hold_depth_contrast(points), points, rtol=1e-6)


def test_the_objective_and_the_trainer_config_pass_it_on():
    """PLNetPriors(hold_depth_contrast=True) holds it in L_pc and L_lc; TrainConfig.hold_depth_contrast
    reaches the PLNet adapter's objective; the module forms carry it."""
    from adapters.plnet import objective
    from plnet_plugin.baseline.config import TrainConfig

    planes, lines = labels()
    priors = {hold: PLNetPriors(PriorWeights(cos=0.0), num_plane_sets=64, num_line_sets=16, hold_depth_contrast=hold)
              for hold in (False, True)}
    slopes = {}
    for hold, module in priors.items():
        contrast = torch.ones((), requires_grad=True)
        depth, _ = bumpy_room(contrast)
        total = module({"depth": depth}, {"K": K, "plane_labels": planes, "line_labels": lines},
                       generator=torch.Generator().manual_seed(0))["total"]
        (slopes[hold],) = torch.autograd.grad(total, contrast)
    assert slopes[False] > 0 and abs(float(slopes[True])) < 1e-6 * float(slopes[False]) + 1e-9
    assert objective(TrainConfig(hold_depth_contrast=True).resolve()).hold_depth_contrast
    assert not objective(TrainConfig().resolve()).hold_depth_contrast
    assert pp.PlaneConsistency(hold_contrast=True).hold_contrast and not pp.LineConsistency().hold_contrast
