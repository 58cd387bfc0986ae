"""Rays, back-projection, the planar-coefficient conversion, PlanarHead and wrap_depth_net."""

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import nn

import plnet_plugin as pp

K = torch.tensor([[[50.0, 0.0, 15.5], [0.0, 60.0, 11.0], [0.0, 0.0, 1.0]]])


def test_pixel_rays_formula_at_integer_pixels():
    rays = pp.pixel_rays(K, 24, 32)
    assert rays.shape == (1, 3, 24, 32)
    v, u = 7, 20
    assert rays[0, 0, v, u].item() == pytest.approx((u - 15.5) / 50.0)
    assert rays[0, 1, v, u].item() == pytest.approx((v - 11.0) / 60.0)
    assert torch.all(rays[:, 2] == 1)


def test_pixel_rays_match_inverse_intrinsics():
    rays = pp.pixel_rays(K, 5, 6)
    v, u = torch.meshgrid(torch.arange(5.0), torch.arange(6.0), indexing="ij")
    pix = torch.stack([u, v, torch.ones_like(u)]).view(3, -1)
    expected = (torch.linalg.inv(K[0]) @ pix).view(3, 5, 6)
    assert torch.allclose(rays[0], expected, atol=1e-6)


def test_scale_intrinsics_matches_strided_rays():
    full = pp.pixel_rays(K, 24, 32)
    half = pp.pixel_rays(pp.scale_intrinsics(K, 0.5, 0.5), 12, 16)
    assert torch.allclose(full[..., ::2, ::2], half, atol=1e-6)


def test_backproject_reprojects_to_pixels():
    depth = torch.rand(1, 1, 24, 32) * 4 + 0.5
    pts = pp.backproject(depth, pp.pixel_rays(K, 24, 32))
    proj = torch.einsum("ij,jhw->ihw", K[0], pts[0])
    u = proj[0] / proj[2]
    v = proj[1] / proj[2]
    assert torch.allclose(u[3], torch.arange(32.0), atol=1e-4)
    assert torch.allclose(v[:, 5], torch.arange(24.0), atol=1e-4)
    assert torch.allclose(pts[:, 2:], depth)


def test_plane_coefficients_reproduce_inverse_depth():
    # plane n . X = d with unit n and d > 0 seen by the camera; c = n / d gives 1/Z = c . p
    n = torch.tensor([0.2, -0.9, -0.3])
    n = n / n.norm()
    d = 1.7
    rays = pp.pixel_rays(K, 24, 32)
    depth = d / (n.view(1, 3, 1, 1) * rays).sum(1, keepdim=True)
    coeff = (n / d).view(1, 3, 1, 1).expand(1, 3, 24, 32)
    visible = depth > 0
    _, disp = pp.coefficients_to_disparity(coeff, rays, modulation=False)
    assert torch.allclose(disp[visible], (1.0 / depth)[visible], rtol=1e-5)
    normal = pp.coefficients_to_normals(coeff)
    assert torch.allclose(normal[0, :, 0, 0], -n, atol=1e-6)


def test_modulation_formula():
    raw = torch.randn(2, 3, 4, 5)
    rays = pp.pixel_rays(K, 4, 5)
    coeff, disp = pp.coefficients_to_disparity(raw, rays, modulation=True)
    expected = raw + raw.norm(dim=1, keepdim=True) / rays.norm(dim=1, keepdim=True) * rays
    assert torch.allclose(coeff, expected)
    assert torch.allclose(disp, (coeff * rays).sum(1, keepdim=True).clamp_min(0))
    # |c~||p|(1 + cos theta)
    cos = (raw * rays).sum(1, keepdim=True) / (raw.norm(dim=1, keepdim=True) * rays.norm(dim=1, keepdim=True))
    assert torch.allclose(disp, raw.norm(dim=1, keepdim=True) * rays.norm(dim=1, keepdim=True) * (1 + cos), atol=1e-5)


finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, width=32)


@settings(max_examples=200, deadline=None)
@given(raw=st.lists(finite, min_size=3, max_size=3), u=st.integers(0, 31), v=st.integers(0, 23))
def test_modulation_never_gives_negative_disparity(raw, u, v):
    rays = pp.pixel_rays(K, 24, 32)[..., v : v + 1, u : u + 1]
    raw_t = torch.tensor(raw, dtype=torch.float32).view(1, 3, 1, 1)
    _, disp = pp.coefficients_to_disparity(raw_t, rays, modulation=True)
    assert disp.item() >= 0


def test_without_modulation_negative_becomes_zero():
    rays = pp.pixel_rays(K, 2, 2)
    raw = torch.tensor([0.0, 0.0, -1.0]).view(1, 3, 1, 1).expand(1, 3, 2, 2)
    _, disp = pp.coefficients_to_disparity(raw, rays, modulation=False)
    assert torch.all(disp == 0)


def test_planar_head_outputs_and_gradients():
    head = pp.PlanarHead(in_channels=16)
    feats = torch.randn(2, 16, 12, 16, requires_grad=True)
    out = head(feats, pp.pixel_rays(K, 12, 16))
    assert set(out) == {"raw", "coeff", "normal", "disp", "depth"}
    assert out["coeff"].shape == (2, 3, 12, 16) and out["depth"].shape == (2, 1, 12, 16)
    assert torch.allclose(out["depth"], 1.0 / (out["disp"] + 1e-7))
    assert torch.allclose(out["normal"].norm(dim=1), torch.ones(2, 12, 16), atol=1e-5)
    out["depth"].mean().backward()
    assert feats.grad is not None and torch.isfinite(feats.grad).all()


def test_planar_head_bounds_are_smooth_and_inside():
    head = pp.PlanarHead(in_channels=4, min_depth=0.1, max_depth=10.0)
    disp = torch.logspace(-4, 3, 50).view(1, 1, 5, 10)
    bounded = head.bound_disparity(disp)
    assert torch.all(bounded >= 1 / 10.0) and torch.all(bounded <= 1 / 0.1 + 1e-6)
    assert torch.all(bounded.flatten().diff() >= 0)  # monotonic
    small = torch.tensor([1e-4, 1e-3]).view(1, 1, 1, 2)
    assert torch.allclose(head.bound_disparity(small) - 0.1, small, rtol=1e-3)  # ~ 1/max + disp near 1/max
    out = head(torch.randn(1, 4, 5, 6) * 100, pp.pixel_rays(K, 5, 6))
    assert out["depth"].min() >= 0.1 - 1e-5 and out["depth"].max() <= 10.0 + 1e-4


def test_planar_head_plane_initialisation_starts_on_the_fronto_parallel_plane():
    """init_depth d: every feature map gives Z = 2d / (1 + |p|) with modulation (d on the optical
    axis) and Z = d without; the weights still get gradients, and random init does not start flat."""
    torch.manual_seed(0)
    rays = pp.pixel_rays(K, 12, 16)
    feats = torch.randn(2, 16, 12, 16)
    head = pp.PlanarHead(in_channels=16, init_depth=3.0)
    out = head(feats, rays)
    expected = (2 * 3.0 / (1 + rays.norm(dim=1, keepdim=True))).expand(2, 1, 12, 16)
    torch.testing.assert_close(out["depth"], expected, rtol=1e-5, atol=0)
    flat = pp.PlanarHead(in_channels=16, modulation=False, init_depth=3.0)(feats, rays)["depth"]
    torch.testing.assert_close(flat, torch.full_like(flat, 3.0), rtol=1e-5, atol=0)
    out["depth"].mean().backward()
    assert head.conv[1].weight.grad.abs().sum() > 0
    random = pp.PlanarHead(in_channels=16)(feats, rays)["depth"]
    assert random.std() / random.mean() > 10 * (expected.std() / expected.mean())
    wrapped = pp.wrap_depth_net(nn.Sequential(nn.Conv2d(3, 16, 3, padding=1)), {0: "0"}, 16, init_depth=2.0)
    torch.testing.assert_close(wrapped(torch.rand(1, 3, 12, 16), rays)[0]["depth"][:, :, 6, 8],
                               torch.tensor([[4.0 / (1 + float(rays[0, :, 6, 8].norm()))]]), rtol=1e-5, atol=0)


def test_disparity_parameterisation_keeps_each_point_on_its_plane_within_the_depth_range():
    """c . X = 1 at every predicted point X = depth p (the local plane passes through it), depth in
    [min_depth, max_depth], the slope channels are the raw ones, and L_cos reaches the slopes."""
    torch.manual_seed(0)
    rays = pp.pixel_rays(K, 12, 16)
    head = pp.PlanarHead(in_channels=16, min_depth=0.5, max_depth=20.0, parameterisation="disparity")
    with torch.no_grad():
        head.conv[1].weight.mul_(30)  # raw outputs far past the sigmoid's middle and in every direction
    out = head(torch.randn(2, 16, 12, 16), rays)
    points = pp.backproject(out["depth"], rays)
    torch.testing.assert_close((out["coeff"] * points).sum(1), torch.ones(2, 12, 16), rtol=1e-5, atol=1e-5)
    assert out["depth"].min() >= 0.5 and out["depth"].max() <= 20.0
    assert out["raw"][:, 0].abs().max() > 10
    torch.testing.assert_close(out["coeff"][:, :2], out["raw"][:, 1:])
    pp.planar_smoothness(out["coeff"], torch.rand(2, 3, 12, 16)).backward()
    assert head.conv[1].weight.grad[1:].abs().sum() > 0
    with pytest.raises(ValueError, match="min_depth and max_depth"):
        pp.PlanarHead(4, parameterisation="disparity")
    with pytest.raises(ValueError, match="parameterisation"):
        pp.PlanarHead(4, parameterisation="normals")


def test_a_disparity_head_becomes_a_planar_head_with_the_same_depth():
    from plnet_plugin.baseline.decoder import DisparityHead

    torch.manual_seed(1)
    disparity = DisparityHead(16, 0.1, 10.0)
    feats = torch.randn(2, 16, 12, 16)
    planar = pp.PlanarHead.from_disparity_conv(disparity.conv, 0.1, 10.0)
    out = planar(feats, pp.pixel_rays(K, 12, 16))
    torch.testing.assert_close(out["depth"], disparity(feats)["depth"], rtol=1e-5, atol=1e-6)
    normals = out["normal"]
    torch.testing.assert_close(normals, torch.tensor([0.0, 0.0, -1.0]).view(1, 3, 1, 1).expand_as(normals))
    with pytest.raises(ValueError, match="one output channel"):
        pp.PlanarHead.from_disparity_conv(nn.Conv2d(16, 3, 3), 0.1, 10.0)


def test_planar_head_argument_errors():
    with pytest.raises(ValueError, match="min_depth"):
        pp.PlanarHead(4, min_depth=0.1)
    with pytest.raises(ValueError, match="init_depth"):
        pp.PlanarHead(4, init_depth=0.0)
    head = pp.PlanarHead(4)
    with pytest.raises(ValueError, match="rays"):
        head(torch.randn(1, 4, 5, 6), pp.pixel_rays(K, 6, 5))
    with pytest.raises(ValueError, match="features"):
        head(torch.randn(4, 5, 6), pp.pixel_rays(K, 5, 6))


def test_geometry_argument_errors():
    with pytest.raises(ValueError, match="K"):
        pp.pixel_rays(torch.eye(4), 3, 3)
    with pytest.raises(ValueError, match="depth"):
        pp.backproject(torch.rand(1, 3, 3), pp.pixel_rays(K, 3, 3))
    with pytest.raises(ValueError, match="raw"):
        pp.coefficients_to_disparity(torch.rand(1, 2, 3, 3), pp.pixel_rays(K, 3, 3))


class TinyDecoder(nn.Module):
    """A two-scale decoder in the style of Monodepth2's."""

    def __init__(self):
        super().__init__()
        self.enc = nn.Conv2d(3, 8, 3, stride=2, padding=1)
        self.up1 = nn.Sequential(nn.Conv2d(8, 8, 3, padding=1), nn.ELU())
        self.up0 = nn.Sequential(nn.Conv2d(8, 4, 3, padding=1), nn.ELU())
        self.out = nn.Conv2d(4, 1, 1)

    def forward(self, x):
        f1 = self.up1(self.enc(x))
        f0 = self.up0(nn.functional.interpolate(f1, scale_factor=2, mode="nearest"))
        return torch.sigmoid(self.out(f0))


def test_wrap_depth_net_multiscale_and_gradients():
    net = TinyDecoder()
    wrapped = pp.wrap_depth_net(net, {0: "up0", 1: "up1"}, in_channels={0: 4, 1: 8})
    image = torch.rand(2, 3, 16, 24)
    out = wrapped(image, pp.pixel_rays(K, 16, 24))
    assert out[0]["depth"].shape == (2, 1, 16, 24)
    assert out[1]["depth"].shape == (2, 1, 8, 12)
    # the scale-1 head saw the rays of the halved intrinsics
    half = pp.pixel_rays(pp.scale_intrinsics(K, 0.5, 0.5), 8, 12)
    expected = pp.coefficients_to_disparity(out[1]["raw"], half)[1]
    assert torch.allclose(out[1]["disp"], expected, atol=1e-6)
    (out[0]["depth"].mean() + out[1]["depth"].mean()).backward()
    assert net.enc.weight.grad is not None and net.enc.weight.grad.abs().sum() > 0
    assert net.out.weight.grad is None  # the original sigmoid output is not used


def test_wrap_depth_net_errors():
    with pytest.raises(ValueError, match="not a module"):
        pp.wrap_depth_net(TinyDecoder(), {0: "nope"}, in_channels=4)
    wrapped = pp.wrap_depth_net(TinyDecoder(), {1: "up1"}, in_channels=8)
    with pytest.raises(ValueError, match="does not divide"):
        wrapped(torch.rand(1, 3, 16, 24), pp.pixel_rays(K, 15, 24))
