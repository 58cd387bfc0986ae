"""benchmarks/prior_on_truth.py: which sets straddle rendered planes, and what L_lc says at an occlusion edge."""

import torch
from benchmark_scripts import load_benchmark

import plnet_plugin as pp
from plnet_plugin.sampling import sample_point_sets


def _script():
    return load_benchmark("prior_on_truth")


def test_a_set_straddles_when_its_pixels_span_two_planes_or_touch_no_plane():
    straddles = _script().straddles
    plane_ids = torch.tensor([[[1, 1, 2, 0]]])  # (B=1, H=1, W=4), flat indices 0..3
    idx = torch.tensor([[[0, 1, 0], [0, 1, 2], [2, 2, 2], [1, 3, 1]]])
    assert straddles(plane_ids, idx).tolist() == [[False, True, False, True]]


def test_at_an_occlusion_edge_the_line_term_scores_the_true_depth_above_a_flattened_one():
    """A near wall (depth 2, columns 0-7) in front of a far one (depth 3, columns 8-15), both
    fronto-parallel. The two columns either side of the edge are one line support, as an edge
    detector's band around it is; column 3 is a line on the near wall. On the true depth the
    sets inside the near wall are collinear (0) and the sets across the edge are not (but for
    those that draw a pixel twice, which sampling with replacement allows). The same depth with
    the step removed pays only for the band's own two-pixel width, a quarter of the truth's L_lc
    at most: the term pulls the two walls together."""
    script = _script()
    height = width = 16
    rays = pp.pixel_rays(torch.tensor([[20.0, 0, 8], [0, 20.0, 8], [0, 0, 1]]), height, width)
    truth = torch.full((1, 1, height, width), 2.0)
    truth[..., 8:] = 3.0
    plane_ids = torch.ones(1, height, width, dtype=torch.long)
    plane_ids[..., 8:] = 2
    lines = torch.zeros(1, height, width, dtype=torch.long)
    lines[..., 3] = 1
    lines[..., 7:9] = 2
    idx, _ = sample_point_sets(lines, 64, 3, generator=torch.Generator().manual_seed(0))
    straddling = script.straddles(plane_ids, idx)[0]
    on_truth = script.set_residuals(truth, rays, idx, "L_lc")[0]
    on_flat = script.set_residuals(torch.full_like(truth, 2.5), rays, idx, "L_lc")[0]
    on_edge_line = lines.flatten(1)[0, idx[0, :, 0]] == 2
    assert straddling.any() and (straddling <= on_edge_line).all()
    assert on_truth[~straddling].abs().max() < 1e-6
    assert on_truth[straddling].mean() > 1e-2  # a set drawing one pixel twice is degenerate (0)
    assert on_flat.mean() < 0.25 * on_truth.mean()
    summary = script.summary(on_truth, straddling)
    assert summary["straddling_share_of_value"] > 0.999 and summary["value"] > 0
