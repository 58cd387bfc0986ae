"""The step API as a custom loop meets it: torch images, one image's label maps, normalised inputs, net(img)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

import plnet_plugin as pp


def two_walls(height: int = 48, width: int = 64) -> np.ndarray:
    img = np.full((height, width, 3), 60, np.uint8)
    img[:, width // 2 :] = 200
    img[height // 2 :, :, 1] = 120
    return img


def test_extractors_take_torch_images_as_numpy():
    rgb = two_walls()
    expected_planes = pp.extract_superpixels(rgb)
    expected_lines = pp.extract_lines(rgb)[0]
    hwc = torch.from_numpy(rgb)                                  # what SyntheticScene.render returns
    chw = hwc.permute(2, 0, 1).float() / 255                     # what datasets and networks use
    for image in (hwc, chw):
        assert np.array_equal(pp.extract_superpixels(image), expected_planes)
        assert np.array_equal(pp.extract_lines(image)[0], expected_lines)
        plane, line = pp.PriorMaskSampler().labels(image)
        assert np.array_equal(plane, expected_planes) and np.array_equal(line, expected_lines)


def test_a_normalised_image_is_refused_where_the_range_matters():
    chw = torch.from_numpy(two_walls()).permute(2, 0, 1).float() / 255
    normalised = (chw - 0.45) / 0.225
    for extract in (pp.extract_superpixels, pp.extract_lines, pp.PriorMaskSampler().labels):
        with pytest.raises(ValueError, match=r"in \[0, 1\].*un-normalise"):
            extract(normalised)
    with pytest.raises(ValueError, match=r"image must hold colours in \[0, 1\]"):
        pp.planar_smoothness(torch.rand(1, 3, 48, 64), normalised[None])
    pp.planar_smoothness(torch.rand(1, 3, 48, 64), chw[None])   # [0, 1] passes


def test_losses_take_one_image_label_map_or_name_the_fix():
    rays = pp.pixel_rays(torch.tensor([[40.0, 0, 31.5], [0, 40.0, 23.5], [0, 0, 1]]), 48, 64)
    points = pp.backproject(1.0 / (0.5 + 0.2 * rays[:, :1]), rays)          # a plane: zero loss
    plane_np, line_np = pp.PriorMaskSampler().labels(two_walls())             # numpy (H, W) int32
    generator = torch.Generator().manual_seed(0)
    single = pp.plane_consistency(points, plane_np, generator=generator)
    batched = pp.plane_consistency(points, torch.from_numpy(plane_np)[None].long(), generator=generator.manual_seed(0))
    assert single.item() == pytest.approx(batched.item()) and single.item() < 1e-6
    lines = pp.line_consistency(points, torch.from_numpy(line_np), generator=generator.manual_seed(1))
    assert lines.item() == pytest.approx(pp.line_consistency(points, torch.from_numpy(line_np)[None], generator=generator.manual_seed(1)).item())
    with pytest.raises(ValueError, match=r"one image's map.*torch\.stack"):
        pp.plane_consistency(points.expand(2, -1, -1, -1), torch.from_numpy(plane_np))


def test_intrinsics_bound_net_gives_planar_depth_to_code_that_calls_net_img():
    torch.manual_seed(0)
    net = nn.Sequential(nn.Conv2d(3, 8, 3, padding=1), nn.ELU(), nn.Conv2d(8, 1, 1))
    planar = pp.wrap_depth_net(net, {0: "1"}, in_channels=8)
    bound = pp.IntrinsicsBoundNet(planar)
    K = torch.tensor([[[10.0, 0, 3.5], [0, 12.0, 2.5], [0, 0, 1]]]).repeat(2, 1, 1)
    K[1, 0, 0] = 20.0
    images = torch.rand(2, 3, 6, 8)

    def framework_loss(depth_net, tgt, ref):       # the framework only ever calls depth_net(img)
        return depth_net(tgt).mean() + depth_net(ref).mean()

    with bound.bind(K) as calls:
        framework_loss(bound, images, images.flip(-1))
    assert [c[0] is images for c in calls] == [True, False]
    expected = planar(images, pp.pixel_rays(K, 6, 8))[0]["depth"]
    assert torch.allclose(calls[0][1][0]["depth"], expected)
    assert not torch.allclose(expected[0], expected[1])            # per-image K reached the head
    with pytest.raises(ValueError, match="bind"):
        bound(images)
    default = pp.IntrinsicsBoundNet(planar, intrinsics=K[0])
    assert torch.allclose(default(images[:1]), expected[:1])


def one_image_step():
    """The README's wrap snippet on one image: a single-scale head dict and one image's label maps."""
    torch.manual_seed(0)
    K = torch.tensor([[[40.0, 0, 31.5], [0, 40.0, 23.5], [0, 0, 1]]])
    head = pp.PlanarHead(in_channels=4)
    out = {0: head(torch.randn(1, 4, 48, 64), pp.pixel_rays(K, 48, 64))}
    image = torch.from_numpy(two_walls()).permute(2, 0, 1).float()[None] / 255
    plane, line = pp.PriorMaskSampler().labels(image[0])
    batch = {"K": K, "image": image, "plane_labels": torch.from_numpy(plane), "line_labels": torch.from_numpy(line)}
    return out, batch


def test_priors_take_the_single_scale_head_dict_and_one_image_label_maps():
    out, batch = one_image_step()
    assert set(out[0]) == {"disp", "normal", "raw", "coeff", "depth"}
    single = pp.PLNetPriors(seed=3)(out[0], batch)                  # out[0], (H, W) labels
    batched = {**batch, "plane_labels": batch["plane_labels"][None], "line_labels": batch["line_labels"][None]}
    reference = pp.PLNetPriors(seed=3)(out, batched)
    assert sorted(single) == ["loss/cos", "loss/lc", "loss/pc", "total"]
    for key in single:
        assert single[key].item() == pytest.approx(reference[key].item())


def test_priors_draw_from_their_own_seeded_generator_and_never_from_the_global_one():
    out, batch = one_image_step()
    torch.manual_seed(123)
    before = torch.get_rng_state()
    priors = pp.PLNetPriors(seed=5)
    first, second = (priors(out, batch)["loss/pc"].item() for _ in range(2))
    assert torch.equal(torch.get_rng_state(), before)
    assert first != second                                           # the generator moves on
    assert pp.PLNetPriors(seed=5)(out, batch)["loss/pc"].item() == first   # seeded once, reproducibly
    state = priors.get_rng_state()
    third = priors(out, batch)["loss/pc"].item()
    restored = pp.PLNetPriors(seed=0)
    restored.set_rng_state(state)
    assert restored(out, batch)["loss/pc"].item() == third           # what a checkpoint restores
