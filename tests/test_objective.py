"""PLNetPriors / PriorWeights: the framework-free training-step API (plnet_plugin.objective)."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

import plnet_plugin as pp
from plnet_plugin.objective import PLNetPriors, PriorWeights

H, W = 24, 32


def make_K(batch: int = 2) -> torch.Tensor:
    return torch.tensor([[30.0, 0, 15.5], [0, 30.0, 11.5], [0, 0, 1]]).expand(batch, 3, 3).clone()


def make_labels(batch: int = 2) -> tuple[torch.Tensor, torch.Tensor]:
    planes = torch.zeros(batch, H, W, dtype=torch.long)
    planes[:, :, : W // 2] = 1
    planes[:, :, W // 2 :] = 2
    planes[:, : H // 3] = 3
    lines = torch.zeros(batch, H, W, dtype=torch.long)
    lines[:, 5, 2:30] = 1
    lines[:, 3:20, 7] = 2
    return planes, lines


def make_batch(batch: int = 2, seed: int = 0) -> dict:
    planes, lines = make_labels(batch)
    image = torch.rand(batch, 3, H, W, generator=torch.Generator().manual_seed(seed))
    return {"K": make_K(batch), "image": image, "plane_labels": planes, "line_labels": lines}


def head_outputs(batch: int = 2, scales=(0,), seed: int = 0) -> tuple[dict, list[pp.PlanarHead]]:
    torch.manual_seed(seed)
    heads, outputs = [], {}
    for s in scales:
        head = pp.PlanarHead(in_channels=4)
        h, w = H // 2**s, W // 2**s
        rays = pp.pixel_rays(pp.scale_intrinsics(make_K(batch), w / W, h / H), h, w)
        outputs[s] = head(torch.randn(batch, 4, h, w), rays)
        heads.append(head)
    return outputs, heads


def tilted_plane_depth(batch: int = 2) -> torch.Tensor:
    """Depth of the plane n . X = d with n = (0.2, -0.3, 1)/|.|, d = 3: Z = d / (n . p)."""
    rays = pp.pixel_rays(make_K(batch), H, W)
    n = torch.tensor([0.2, -0.3, 1.0])
    n = n / n.norm()
    return 3.0 / (rays * n.view(1, 3, 1, 1)).sum(1, keepdim=True)


def test_default_weights_are_the_papers():
    w = PriorWeights()
    assert (w.cos, w.pc, w.lc, w.ssp) == (0.2, 2.0, 0.5, 0.0)
    assert w.active() == ("cos", "pc", "lc")


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), "1"])
def test_bad_weight_raises(bad):
    with pytest.raises(ValueError, match="PriorWeights.pc"):
        PriorWeights(pc=bad)


def test_terms_equal_the_individual_losses_called_directly():
    outputs, _ = head_outputs()
    batch = make_batch()
    terms = PLNetPriors()(outputs, batch, generator=torch.Generator().manual_seed(7))

    g = torch.Generator().manual_seed(7)   # PLNetPriors draws plane sets first, then line sets
    plane_sets = pp.sample_point_sets(batch["plane_labels"], 512, 4, generator=g)
    line_sets = pp.sample_point_sets(batch["line_labels"], 128, 3, generator=g)
    points = pp.backproject(outputs[0]["depth"], pp.pixel_rays(batch["K"], H, W))
    expected = {
        "loss/cos": 0.2 * pp.planar_smoothness(outputs[0]["coeff"], batch["image"]),
        "loss/pc": 2.0 * pp.plane_consistency(points, keysets=plane_sets),
        "loss/lc": 0.5 * pp.line_consistency(points, keysets=line_sets),
    }
    assert sorted(terms) == sorted(expected) + ["total"]
    for name, value in expected.items():
        torch.testing.assert_close(terms[name], value)
    torch.testing.assert_close(terms["total"], sum(expected.values()))


def test_output_forms_are_equivalent():
    outputs, _ = head_outputs()
    batch = make_batch()
    by_scale = PLNetPriors()(outputs, batch, generator=torch.Generator().manual_seed(1))
    by_key = PLNetPriors()(
        {"coeff": outputs[0]["coeff"], "depth": {0: outputs[0]["depth"]}}, batch, generator=torch.Generator().manual_seed(1)
    )
    for name in by_scale:
        torch.testing.assert_close(by_scale[name], by_key[name])


@pytest.mark.parametrize("off", ["cos", "pc", "lc"])
def test_zero_weight_switches_a_term_off(off):
    outputs, _ = head_outputs()
    weights = PriorWeights(**{off: 0.0})
    terms = PLNetPriors(weights)(outputs, make_batch(), generator=torch.Generator().manual_seed(0))
    assert f"loss/{off}" not in terms
    kept = [n for n in terms if n != "total"]
    assert len(kept) == 2
    torch.testing.assert_close(terms["total"], sum(terms[n] for n in kept))
    full = PLNetPriors()(outputs, make_batch(), generator=torch.Generator().manual_seed(0))
    same_draws = [n for n in kept if not (off == "pc" and n == "loss/lc")]   # line sets follow plane sets
    for name in same_draws:
        torch.testing.assert_close(terms[name], full[name])


def test_all_weights_zero_needs_no_inputs_and_gives_zero():
    outputs, _ = head_outputs()
    terms = PLNetPriors(PriorWeights(cos=0, pc=0, lc=0))(outputs, {})
    assert list(terms) == ["total"] and float(terms["total"]) == 0.0


def test_plane_and_line_terms_vanish_on_a_true_plane():
    depth = tilted_plane_depth()
    planes, lines = make_labels()
    batch = {"K": make_K(), "plane_labels": planes, "line_labels": lines}
    priors = PLNetPriors(PriorWeights(cos=0.0))
    flat = priors({"depth": depth}, batch, generator=torch.Generator().manual_seed(0))
    assert float(flat["loss/pc"]) < 1e-5 and float(flat["loss/lc"]) < 1e-5
    bumpy = depth * (1 + 0.05 * torch.rand(depth.shape, generator=torch.Generator().manual_seed(3)))
    rough = priors({"depth": bumpy}, batch, generator=torch.Generator().manual_seed(0))
    assert float(rough["loss/pc"]) > 100 * float(flat["loss/pc"]) + 1e-4
    assert float(rough["loss/lc"]) > 100 * float(flat["loss/lc"]) + 1e-4


def test_multi_scale_averages_weighted_terms_and_upsamples_inverse_depth():
    outputs, _ = head_outputs(scales=(0, 1))
    batch = make_batch()
    half = F.interpolate(batch["image"], (H // 2, W // 2), mode="bilinear", align_corners=False, antialias=True)
    images = {0: batch["image"], 1: half}
    priors = PLNetPriors(scales=(0, 1))
    terms = priors(outputs, {**batch, "image": images}, generator=torch.Generator().manual_seed(2))
    cos = [0.2 / 2**s * pp.planar_smoothness(outputs[s]["coeff"], images[s]) for s in (0, 1)]
    torch.testing.assert_close(terms["loss/cos"], (cos[0] + cos[1]) / 2)
    # a full-resolution image is resized the same way internally
    from_full = priors(outputs, batch, generator=torch.Generator().manual_seed(2))
    torch.testing.assert_close(from_full["loss/cos"], terms["loss/cos"])

    g = torch.Generator().manual_seed(2)
    plane_sets = pp.sample_point_sets(batch["plane_labels"], 512, 4, generator=g)
    rays = pp.pixel_rays(batch["K"], H, W)
    up = 1 / F.interpolate(1 / outputs[1]["depth"], (H, W), mode="bilinear", align_corners=False)
    pc = [2.0 * pp.plane_consistency(pp.backproject(d, rays), keysets=plane_sets) for d in (outputs[0]["depth"], up)]
    torch.testing.assert_close(terms["loss/pc"], (pc[0] + pc[1]) / 2)


def test_gradients_reach_the_head():
    outputs, heads = head_outputs()
    PLNetPriors()(outputs, make_batch(), generator=torch.Generator().manual_seed(0))["total"].backward()
    grad = heads[0].conv[1].weight.grad
    assert grad is not None and torch.isfinite(grad).all() and grad.abs().sum() > 0


def test_images_without_labels_give_zero_with_graph():
    outputs, heads = head_outputs()
    batch = make_batch()
    batch["plane_labels"] = torch.zeros_like(batch["plane_labels"])
    terms = PLNetPriors(PriorWeights(cos=0, lc=0))(outputs, batch)
    assert terms["loss/pc"].detach().item() == 0.0 and terms["total"].requires_grad


@pytest.mark.parametrize(
    "drop, match",
    [("K", r"batch\['K'\]"), ("image", r"batch\['image'\]"), ("plane_labels", "plane_labels"), ("line_labels", "line_labels")],
)
def test_missing_batch_keys_raise_clear_errors(drop, match):
    outputs, _ = head_outputs()
    batch = make_batch()
    del batch[drop]
    with pytest.raises(ValueError, match=match):
        PLNetPriors()(outputs, batch)


def test_missing_outputs_raise_clear_errors():
    outputs, _ = head_outputs()
    with pytest.raises(ValueError, match="cos needs outputs 'coeff'"):
        PLNetPriors()({"depth": outputs[0]["depth"]}, make_batch())
    with pytest.raises(ValueError, match=r"needs outputs 'depth' at scales \[1\]"):
        PLNetPriors(PriorWeights(cos=0), scales=(0, 1))(outputs, make_batch())
    with pytest.raises(ValueError, match="unknown keys"):
        PLNetPriors()({"disparity": outputs[0]["disp"]}, make_batch())
    with pytest.raises(ValueError, match="cos needs outputs 'coeff'"):   # a head dict's disp alone: no coeff
        PLNetPriors()({"disp": outputs[0]["disp"]}, make_batch())
    with pytest.raises(ValueError, match="integer"):
        batch = make_batch()
        batch["plane_labels"] = batch["plane_labels"].float()
        PLNetPriors()(outputs, batch)


@pytest.mark.parametrize("kwargs", [dict(scales=()), dict(scales=(0, 0)), dict(num_plane_sets=0), dict(weights=1.0)])
def test_bad_configuration_raises(kwargs):
    with pytest.raises(ValueError):
        PLNetPriors(**kwargs)


def test_extract_labels_computes_the_priors_from_the_image():
    from plnet_plugin.priors.sampler import PriorMaskSampler

    outputs, _ = head_outputs()
    image = torch.full((2, 3, H, W), 0.2)
    image[:, :, :, W // 2 :] = 0.8   # two flat regions and one vertical edge
    batch = {"K": make_K(), "image": image}
    with pytest.raises(ValueError, match="extract_labels=True"):
        PLNetPriors()(outputs, batch)
    terms = PLNetPriors(extract_labels=True)(outputs, batch, generator=torch.Generator().manual_seed(4))
    planes, lines = PriorMaskSampler(cache=False).batch_labels(image)
    direct = PLNetPriors()(
        outputs, {**batch, "plane_labels": planes, "line_labels": lines}, generator=torch.Generator().manual_seed(4)
    )
    assert planes.max() > 0
    for name in direct:
        torch.testing.assert_close(terms[name], direct[name])


def test_ssp_term_is_p2nets_loss_weighted():
    big_h, big_w = 48, 64
    K = torch.tensor([[[60.0, 0, 31.5], [0, 60.0, 23.5], [0, 0, 1]]])
    rays = pp.pixel_rays(K, big_h, big_w)
    depth = (2.0 + torch.rand(1, 1, big_h, big_w, generator=torch.Generator().manual_seed(0))).requires_grad_()
    planes = torch.ones(1, big_h, big_w, dtype=torch.long)
    planes[:, :, big_w // 2 :] = 2   # two regions of 1536 px, above P2Net's 1000 px minimum
    priors = PLNetPriors(PriorWeights(cos=0, pc=0, lc=0, ssp=0.05))
    terms = priors({"depth": depth}, {"K": K, "plane_labels": planes})
    expected = 0.05 * pp.SuperpixelPlaneLoss()(depth, rays, planes)
    assert sorted(terms) == ["loss/ssp", "total"] and expected.item() > 0
    torch.testing.assert_close(terms["loss/ssp"], expected)
    terms["total"].backward()
    assert depth.grad.abs().sum() > 0


def test_warmup_scales_the_consistency_terms_by_the_step():
    outputs, _ = head_outputs()
    batch = make_batch()
    full = PLNetPriors()(outputs, batch, generator=torch.Generator().manual_seed(5))
    ramped = PLNetPriors(warmup_steps=8)
    for step, factor in ((0, 0.0), (2, 0.25), (8, 1.0), (30, 1.0)):
        terms = ramped(outputs, batch, generator=torch.Generator().manual_seed(5), step=step)
        torch.testing.assert_close(terms["loss/cos"], full["loss/cos"], rtol=0, atol=0)
        for name in ("loss/pc", "loss/lc"):
            torch.testing.assert_close(terms[name], factor * full[name])
    with pytest.raises(ValueError, match="warmup_steps"):
        PLNetPriors(warmup_steps=-1)


def test_the_per_scale_parts_add_up_to_the_call():
    """keysets once, then smoothness and consistency scale by scale: the trainer's way of calling."""
    outputs, _ = head_outputs(scales=(0, 1))
    batch = make_batch()
    priors = PLNetPriors(scales=(0, 1), warmup_steps=4)
    terms = priors(outputs, batch, generator=torch.Generator().manual_seed(9), step=1)
    keysets = priors.keysets(batch["plane_labels"], batch["line_labels"], torch.Generator().manual_seed(9))
    assert keysets["plane"][0].shape == (2, 512, 4) and keysets["line"][0].shape == (2, 128, 3)
    rays = pp.pixel_rays(batch["K"], H, W)
    parts = {"cos": [], "pc": [], "lc": []}
    for s in (0, 1):
        image = F.interpolate(batch["image"], (H // 2**s, W // 2**s), mode="bilinear", align_corners=False,
                              antialias=True) if s else batch["image"]
        parts["cos"].append(priors.smoothness(outputs[s]["coeff"], image, s))
        depth = outputs[s]["depth"] if s == 0 else 1 / F.interpolate(1 / outputs[s]["depth"], (H, W), mode="bilinear")
        for name, value in priors.consistency(pp.backproject(depth, rays), keysets, step=1).items():
            parts[name].append(value)
    torch.testing.assert_close(parts["cos"][1], 0.1 * pp.planar_smoothness(outputs[1]["coeff"], image))
    for name, values in parts.items():
        torch.testing.assert_close(terms[f"loss/{name}"], torch.stack(values).mean())


def test_scale_weight_halves_per_scale():
    from plnet_plugin.objective import scale_weight

    assert [scale_weight(1e-3, s) for s in range(4)] == [1e-3, 5e-4, 2.5e-4, 1.25e-4]
