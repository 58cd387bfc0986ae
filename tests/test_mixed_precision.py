"""Mixed precision: L_pc, L_lc and PlanarHead compute their geometry in float32 from float16 and
bfloat16 inputs, on the CPU, as from the same values in float32."""

from __future__ import annotations

import pytest
import torch

import plnet_plugin as pp

LOW = [torch.float16, torch.bfloat16]


def near_plane_points(height: int = 16, width: int = 16) -> torch.Tensor:
    """Camera points of a slanted wall at 2-3 m with millimetre bumps: small triple products."""
    rays = pp.pixel_rays(torch.tensor([[[20.0, 0, 7.5], [0, 20.0, 7.5], [0, 0, 1]]]), height, width)
    depth = 2.0 + 0.5 * rays[:, :1] + 1e-3 * torch.rand(1, 1, height, width, generator=torch.Generator().manual_seed(0))
    return pp.backproject(depth, rays)


@pytest.mark.parametrize("dtype", LOW)
@pytest.mark.parametrize("loss", [pp.plane_consistency, pp.line_consistency])
def test_consistency_losses_of_low_precision_points_equal_float32_on_the_same_values(loss, dtype):
    points = near_plane_points().to(dtype)
    labels = torch.ones(1, 16, 16, dtype=torch.long)
    low = loss(points, labels, generator=torch.Generator().manual_seed(1))
    full = loss(points.float(), labels, generator=torch.Generator().manual_seed(1))
    assert low.dtype == torch.float32 and full > 0
    torch.testing.assert_close(low, full, rtol=1e-6, atol=0)


@pytest.mark.parametrize("dtype", LOW)
def test_planar_head_geometry_is_float32_and_finite_where_the_disparity_is_clipped(dtype):
    torch.manual_seed(0)
    head = pp.PlanarHead(8, modulation=False).to(dtype)
    features = torch.randn(1, 8, 12, 16).to(dtype)
    rays = pp.pixel_rays(torch.tensor([[[20.0, 0, 8], [0, 20.0, 6], [0, 0, 1]]]), 12, 16)
    out = head(features, rays.to(dtype))
    coeff, disp = pp.coefficients_to_disparity(out["raw"], rays.to(dtype).float(), modulation=False)
    assert (disp == 0).any() and (disp > 0).any()                  # ReLU(c~ . p) clips somewhere
    for name in ("raw", "coeff", "normal", "disp", "depth"):
        assert out[name].dtype == torch.float32, name
    assert torch.isfinite(out["depth"]).all()
    torch.testing.assert_close(out["disp"], disp, rtol=0, atol=0)
    torch.testing.assert_close(out["depth"], 1.0 / (disp + 1e-7), rtol=1e-6, atol=0)
