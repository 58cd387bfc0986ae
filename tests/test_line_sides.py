"""split_line_sides: a line's support split by side, so that L_lc's sets lie on one surface."""

import pytest
import torch

import plnet_plugin as pp
from plnet_plugin.line_sides import split_line_sides
from plnet_plugin.objective import PLNetPriors, PriorWeights
from plnet_plugin.priors.lines import rasterize_segments

H, W = 48, 64
K = torch.tensor([[[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]]])


def occlusion(edge_x: float = 30.5, slope: float = 0.0):
    """A wall at depth 2 left of an image line through (edge_x, 0) with ``slope`` px of x per row,
    and a farther, tilted wall right of it: an occluding edge. Returns the depth (1, 1, H, W), the
    edge's support as LSD labels it (pixels closer than 1 px to the segment) and the surface ids."""
    y, x = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64), indexing="ij")
    near = x < edge_x + slope * y
    rays = pp.pixel_rays(K.double(), H, W)
    far = 4.0 / (rays * torch.tensor([0.3, 0.1, 1.0], dtype=torch.float64).view(1, 3, 1, 1)).sum(1, keepdim=True)
    depth = torch.where(near, torch.full_like(far, 2.0), far)
    segment = [[edge_x + slope * 2, 2.0, edge_x + slope * (H - 3), H - 3.0]]
    support = torch.from_numpy(rasterize_segments(segment, H, W)).long()[None]
    return depth, support, near


@pytest.mark.parametrize("slope", [0.0, 0.3])
def test_each_side_of_an_occluding_edge_lies_on_one_surface(slope):
    depth, support, near = occlusion(slope=slope)
    split = split_line_sides(support)
    assert set(split.unique().tolist()) == {0, 1, 2}
    for side in (1, 2):
        on = near[split[0] == side]
        assert on.numel() > 10 and (on.all() or not on.any())    # one surface a side
    assert near[split[0] == 1].all() != near[split[0] == 2].all()   # the two surfaces
    assert ((split > 0) <= (support > 0)).all()


def test_l_lc_on_the_true_depth_is_zero_on_one_side_and_not_across_both():
    """Back-projected, one side of an axis-aligned edge is a 3-D line: L_lc of the true depth is zero
    there (to rounding), while sets drawn across both sides span the depth jump."""
    depth, support, _ = occlusion()
    points = pp.backproject(depth, pp.pixel_rays(K.double(), H, W))
    generator = torch.Generator().manual_seed(0)
    both = pp.line_consistency(points, support, generator=generator)
    one = pp.line_consistency(points, split_line_sides(support), generator=generator)
    assert float(both) > 1e-3 and float(one) < 1e-9


def test_a_one_pixel_wide_support_stays_whole_and_ids_map_to_two_per_line():
    labels = torch.zeros(2, 12, 16, dtype=torch.long)
    labels[0, 5, 1:15] = 3                          # one pixel row: on the axis, kept whole
    labels[1, 2:4, 1:15] = 2                        # two rows: split into 3 and 4
    split = split_line_sides(labels)
    assert split.dtype == torch.int64 and split.shape == labels.shape
    assert (split[0][labels[0] == 3] == 5).all()
    assert (split[1, 2, 1:15] == 3).all() and (split[1, 3, 1:15] == 4).all()
    assert (split[labels == 0] == 0).all()
    assert torch.equal(split_line_sides(labels[1]), split[1])   # (H, W) as one image


def test_pixels_on_the_axis_of_a_wide_oblique_support_are_dropped():
    support = torch.from_numpy(rasterize_segments([[2.0, 3.0, 60.0, 30.0]], H, W)).long()
    split = split_line_sides(support)
    assert ((split == 0) & (support > 0)).any() and (split == 1).sum() > 20 and (split == 2).sum() > 20
    assert split_line_sides(support, margin=0.0).eq(0).sum() < split.eq(0).sum()
    with pytest.raises(ValueError, match="margin"):
        split_line_sides(support, margin=-1.0)
    with pytest.raises(ValueError, match="labels"):
        split_line_sides(support.float()[None, None])


def test_the_objective_draws_on_split_labels_and_the_trainer_config_passes_it_on():
    from adapters.plnet import objective
    from plnet_plugin.baseline.config import TrainConfig

    depth, support, _ = occlusion()
    batch = {"K": K.double(), "plane_labels": torch.ones_like(support), "line_labels": support}
    values = {}
    for sides in ("both", "split"):
        priors = PLNetPriors(PriorWeights(cos=0.0, pc=0.0), num_line_sets=32, line_sides=sides)
        values[sides] = float(priors({"depth": depth}, batch, generator=torch.Generator().manual_seed(0))["loss/lc"])
    assert values["both"] > 1e-4 and values["split"] < 1e-9
    with pytest.raises(ValueError, match="line_index"):
        PLNetPriors(line_sides="split").keysets(None, support, line_index=pp.instance_index(support))
    with pytest.raises(ValueError, match="line_sides"):
        PLNetPriors(line_sides="left")
    assert objective(TrainConfig(line_sides="split").resolve()).line_sides == "split"
    assert objective(TrainConfig().resolve()).line_sides == "both"


def test_a_run_stored_without_line_sides_reads_back_as_both_sides():
    from plnet_plugin.baseline.checkpoint import stored_config
    from plnet_plugin.baseline.config import TrainConfig

    stored = {k: v for k, v in TrainConfig().resolve().to_dict().items() if k != "line_sides"}
    assert stored_config(stored)["line_sides"] == "both"
    assert stored_config({**stored, "line_sides": "split"})["line_sides"] == "split"
