"""The prior-effect experiment (examples/prior_effect.py): the priors flatten and straighten.

The assertions are the measured effects of the committed configuration (see docs/experiments.md):
L_pc at least halves R_plane on the low-texture ground-truth planes; L_lc at least halves R_line
when it sees the lines being scored (exact labels). With the LSD pseudo labels of training, which
find under half of those line pixels at 96x128, it lowers R_line and the line Avg Dev by less
(-21 % R_line, -45 % line Avg Dev), and all priors together lower R_line by 39 %.
"""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "prior_effect.py"


@pytest.fixture(scope="module")
def prior_effect():
    spec = importlib.util.spec_from_file_location("prior_effect", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["prior_effect"] = module  # dataclasses resolve annotations through sys.modules
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("prior_effect", None)


@pytest.fixture(scope="module")
def results(prior_effect):
    out = prior_effect.run(variants=("pe", "pe+pc", "pe+lc", "pe+lc(exact)", "pe+all"))
    return {row["variant"]: row for row in out["rows"]} | {"start": out["start"]}


@pytest.mark.slow
def test_plane_consistency_halves_r_plane_on_low_texture_planes(results):
    pe, pc = results["pe"], results["pe+pc"]
    assert pe["lowtex_plane_num_reliable"] >= 3
    assert pc["lowtex_plane_ratio"] <= 0.5 * pe["lowtex_plane_ratio"]
    assert pc["lowtex_plane_avg_dev"] <= 0.5 * pe["lowtex_plane_avg_dev"]


@pytest.mark.slow
def test_line_consistency_straightens_lines(results):
    pe, lc, full = results["pe"], results["pe+lc"], results["pe+all"]
    assert pe["line_num_reliable"] >= 10
    assert lc["line_ratio"] < pe["line_ratio"]
    assert lc["line_avg_dev"] <= 0.7 * pe["line_avg_dev"]
    assert full["line_ratio"] <= 0.7 * pe["line_ratio"]  # all priors together: -39 % measured


@pytest.mark.slow
def test_line_consistency_halves_r_line_on_the_lines_it_is_given(results):
    pe, exact = results["pe"], results["pe+lc(exact)"]
    assert exact["line_ratio"] <= 0.5 * pe["line_ratio"]
    assert exact["line_avg_dev"] <= 0.5 * pe["line_avg_dev"]


@pytest.mark.slow
def test_all_priors_beat_photometric_only_everywhere(results):
    pe, full = results["pe"], results["pe+all"]
    for key in ("abs_rel", "plane_avg_dev", "plane_ratio", "lowtex_plane_ratio", "line_avg_dev", "line_ratio"):
        assert full[key] < pe[key], key


def test_line_pixels_drop_the_background_beside_an_edge(prior_effect):
    # a fronto-parallel wall at 2 m whose left half is a box face at 1 m; one segment on the box edge
    K = torch.tensor([[20.0, 0, 15.5], [0, 20.0, 11.5], [0, 0, 1]], dtype=torch.float64)
    depth = torch.full((24, 32), 2.0)
    depth[:, :16] = 1.0
    top, bottom = (0 - 11.5) / 20.0, (23 - 11.5) / 20.0  # the edge runs through u = 15.5 at 1 m
    frame = {"depth": depth, "K": K,
             "lines": [{"p2d": [[15.5, 0.0], [15.5, 23.0]], "p3d": [[0.0, top, 1.0], [0.0, bottom, 1.0]]}]}
    labels = prior_effect.line_pixels(frame, tolerance=1.5, min_length_ratio=0.1)
    columns = np.unique(np.nonzero(labels.numpy())[1]).tolist()
    assert columns == [15]  # column 16 is as close to the segment in the image but sees the wall behind
    assert prior_effect.line_pixels(frame, tolerance=1.5, min_length_ratio=0.9).sum() == 0  # too short


def test_low_texture_planes_keep_only_uniform_planes(prior_effect):
    image = torch.zeros(1, 3, 8, 16)
    image[..., 12:] = torch.rand(1, 3, 8, 4, generator=torch.Generator().manual_seed(0))
    planes = torch.ones(1, 8, 16, dtype=torch.long)
    planes[..., 12:] = 2
    low = prior_effect.low_texture_planes(image, planes, threshold=0.05)
    assert torch.equal(low[..., :12], planes[..., :12]) and (low[..., 12:] == 0).all()


def test_config_rejects_bad_values(prior_effect):
    with pytest.raises(ValueError, match="optimizer"):
        prior_effect.PriorEffectConfig(optimizer="lbfgs")
    with pytest.raises(ValueError, match="targets"):
        prior_effect.PriorEffectConfig(targets=(2,))
    with pytest.raises(ValueError, match="variants"):
        prior_effect.run(variants=("pe+xyz",))
