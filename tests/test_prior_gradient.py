"""benchmarks/prior_gradient.py: the cosines between the consistency terms' gradients and the spread's."""

import pytest
import torch
from benchmark_scripts import load_benchmark

import plnet_plugin as pp
from plnet_plugin.sampling import sample_point_sets

K = torch.tensor([[20.0, 0, 8], [0, 20.0, 8], [0, 0, 1]])


class SqueezeNet(torch.nn.Module):
    """A 'depth network' of one weight a: a wall at 2 m with log-depth noise a * n. Lowering a is
    the only way to lower L_pc and L_lc, and it lowers the spread too."""

    def __init__(self, noise: torch.Tensor) -> None:
        super().__init__()
        self.a = torch.nn.Parameter(torch.ones(()))
        self.noise = noise

    def forward(self, color, K):
        return [{"depth": 2.0 * torch.exp(self.a * self.noise)}]


def batch_and_sets():
    generator = torch.Generator().manual_seed(0)
    noise = 1e-2 * torch.randn(2, 1, 16, 16, generator=generator)
    planes = torch.ones(2, 16, 16, dtype=torch.long)
    lines = torch.zeros_like(planes)
    lines[:, [3, 8, 13]] = torch.tensor([1, 2, 3]).view(1, 3, 1)
    batch = {"color": torch.zeros(2, 3, 16, 16), "K": K.expand(2, 3, 3), "depth_gt": torch.full((2, 1, 16, 16), 2.0)}
    batch["depth_gt"] = batch["depth_gt"] * torch.exp(torch.linspace(-0.3, 0.3, 16)).view(1, 1, 1, 16)
    keysets = {"L_pc": sample_point_sets(planes, 256, 4, generator=generator),
               "L_lc": sample_point_sets(lines, 64, 3, generator=generator)}
    return noise, batch, keysets


def test_a_network_that_can_only_squeeze_has_its_whole_gradient_along_the_spread():
    script = load_benchmark("prior_gradient")
    noise, batch, keysets = batch_and_sets()
    row = script.weight_cosines(SqueezeNet(noise), batch, pp.pixel_rays(batch["K"], 16, 16), keysets)
    for term in ("L_pc", "L_lc"):
        assert row["weights"][term] == pytest.approx(1.0, abs=1e-5)   # one weight: the gradients are parallel
        assert row["removed"][term] == pytest.approx(1.0, abs=1e-5)
        assert 0 < row["map"][term] < 1                              # on the map: a part of the squeeze direction
    assert row["spread"] == pytest.approx(float(noise.flatten(1).std(dim=1, unbiased=False).mean()), rel=1e-3)


def test_the_map_cosine_is_zero_on_a_plane_and_positive_on_noise_about_it():
    """A fronto-parallel wall gives L_pc no gradient (cosine 0); log-depth noise on it gives a
    gradient whose descent squeezes that noise (cosine > 0)."""
    script = load_benchmark("prior_gradient")
    noise, batch, keysets = batch_and_sets()
    rays = pp.pixel_rays(batch["K"], 16, 16)
    flat = torch.full((2, 1, 16, 16), 2.0)
    assert script.map_cosine(flat, rays, keysets["L_pc"], "L_pc") == 0.0
    noisy = flat * torch.exp(noise)
    assert script.map_cosine(noisy, rays, keysets["L_pc"], "L_pc") > 0
