"""benchmarks/prior_squeeze.py: the squeeze of a depth map and the consistency terms' answer to it."""

import pytest
import torch
from benchmark_scripts import load_benchmark

import plnet_plugin as pp
from plnet_plugin.losses.plane import tetrahedron_volume6
from plnet_plugin.sampling import sample_point_sets


def _script():
    return load_benchmark("prior_squeeze")


def test_squeeze_scales_each_images_log_depth_about_its_own_mean():
    squeeze = _script().squeeze
    depth = torch.rand(2, 1, 5, 7, generator=torch.Generator().manual_seed(0)) * 3 + 0.5
    log, out = depth.log(), squeeze(depth, 0.4).log()
    mean = log.mean(dim=(2, 3), keepdim=True)
    assert torch.allclose(out.mean(dim=(2, 3), keepdim=True), mean, atol=1e-6)
    assert torch.allclose(out - mean, 0.4 * (log - mean), atol=1e-5)
    assert torch.allclose(squeeze(depth, 0.0), mean.exp().expand_as(depth), atol=1e-6)


@pytest.mark.parametrize("normalisation", ["image", "set"])
@pytest.mark.parametrize("term", ["L_pc", "L_lc"])
def test_both_terms_fall_in_proportion_to_the_contrast_of_small_noise_on_a_plane(term, normalisation):
    """Small log-depth noise on a fronto-parallel wall (its plane, and its image rows as lines):
    every residual is linear in the noise, so squeezing the noise by a scales the term by a
    (elasticity 1, L(0.5) = L / 2), with either normalisation. This is the descent direction the
    benchmark measures on trained networks."""
    script = _script()
    generator = torch.Generator().manual_seed(0)
    depth = 2.0 * torch.exp(1e-3 * torch.randn(2, 1, 16, 16, generator=generator))
    rays = pp.pixel_rays(torch.tensor([[20.0, 0, 8], [0, 20.0, 8], [0, 0, 1]]), 16, 16)
    _, set_size, num_sets, _ = script.TERMS[term]
    labels = torch.ones(2, 16, 16, dtype=torch.long)
    if term == "L_lc":  # three image rows, each a straight line on the wall
        labels = torch.zeros_like(labels)
        labels[:, [3, 8, 13]] = torch.tensor([1, 2, 3]).view(1, 3, 1)
    keysets = sample_point_sets(labels, num_sets, set_size, generator=generator)
    response = script.contrast_response(depth, rays, keysets, term, normalisation)
    assert response["elasticity"] == pytest.approx(1.0, abs=0.02)
    assert response["L(0.5)/L(1)"] == pytest.approx(0.5, abs=0.01)
    assert response["L(1.5)/L(1)"] == pytest.approx(1.5, abs=0.01)


def test_per_set_normalisation_makes_each_set_blind_to_its_own_depth():
    """A set moved along its rays to twice its depth keeps its per-set residual, while the raw
    tetrahedron volume grows eightfold."""
    script = _script()
    sets = torch.randn(5, 4, 3, generator=torch.Generator().manual_seed(1)) + torch.tensor([0.0, 0.0, 3.0])
    volume = tetrahedron_volume6
    per_set = script.per_set(volume)
    assert torch.allclose(per_set(2 * sets), per_set(sets), rtol=1e-5)
    assert torch.allclose(volume(2 * sets), 8 * volume(sets), rtol=1e-5)
