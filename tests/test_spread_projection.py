"""keep_depth_spread: L_pc's and L_lc's weight gradient loses exactly the part that lowers the
predicted depth's spread, and nothing else of the step changes."""

from __future__ import annotations

import pytest
import torch
from tiny_run import tiny_config

import plnet_plugin as pp
from plnet_plugin.baseline.spread_projection import backward_keeping_spread, depth_contrast_to, depth_spread
from plnet_plugin.baseline.trainer import Trainer

K = torch.tensor([[[20.0, 0, 8], [0, 20.0, 6], [0, 0, 1]]])


def small_depth_net() -> torch.nn.Module:
    torch.manual_seed(0)
    return torch.nn.Sequential(torch.nn.Conv2d(3, 8, 3, padding=1), torch.nn.ReLU(), torch.nn.Conv2d(8, 1, 3, padding=1))


def losses(net: torch.nn.Module, image: torch.Tensor):
    """(total, consistency, depth): a photometric stand-in plus L_pc of the net's depth on one plane."""
    depth = torch.exp(net(image))
    labels = torch.ones(1, 12, 16, dtype=torch.long)
    consistency = 2.0 * pp.plane_consistency(pp.backproject(depth, pp.pixel_rays(K, 12, 16)), labels, num_sets=64,
                                             generator=torch.Generator().manual_seed(0))
    photometric = (depth - image.mean(1, keepdim=True) - 1.0).square().mean()
    return photometric + consistency, consistency, depth


def grads(net: torch.nn.Module, loss: torch.Tensor) -> torch.Tensor:
    return torch.cat([g.flatten() for g in torch.autograd.grad(loss, list(net.parameters()), retain_graph=True)])


def test_the_projected_step_keeps_the_spread_and_the_other_terms_gradient():
    net, image = small_depth_net(), torch.rand(1, 3, 12, 16)
    total, consistency, depth = losses(net, image)
    g_pc, g_spread, g_rest = grads(net, consistency), grads(net, depth_spread(depth)), grads(net, total - consistency)
    assert float(g_pc @ g_spread) > 0       # a step down L_pc lowers this net's spread, as in training
    removed = backward_keeping_spread(total, consistency, depth, list(net.parameters()))
    step = torch.cat([p.grad.flatten() for p in net.parameters()])
    projected = step - g_rest
    # what is left of L_pc's gradient is orthogonal to the spread's, and it is L_pc's gradient less a
    # multiple of the spread's
    assert abs(float(projected @ g_spread)) < 1e-5 * float(g_pc.norm() * g_spread.norm())
    factor = float(g_pc @ g_spread / (g_spread @ g_spread))
    assert torch.allclose(projected, g_pc - factor * g_spread, atol=1e-7, rtol=1e-5)
    assert float(removed) == pytest.approx(float((g_pc @ g_spread) ** 2 / (g_spread @ g_spread) / (g_pc @ g_pc)), rel=1e-4)
    assert 0 < float(removed) < 1


def test_a_consistency_gradient_that_raises_the_spread_is_kept_whole():
    net, image = small_depth_net(), torch.rand(1, 3, 12, 16)
    total, _, depth = losses(net, image)
    stretch = -depth_spread(depth)          # a term that a step down raises the spread with
    plain = grads(net, total + stretch)
    removed = backward_keeping_spread(total + stretch, stretch, depth, list(net.parameters()))
    assert float(removed) == 0.0
    assert torch.allclose(torch.cat([p.grad.flatten() for p in net.parameters()]), plain, atol=1e-7, rtol=1e-5)


def test_the_trainer_projects_the_consistency_terms_and_logs_how_much(tmp_path, video):
    """With keep_depth_spread the first step's weights move less along the spread than without;
    the other weights' gradients (the pose network's) are the same."""
    runs = {}
    for keep in (False, True):
        trainer = Trainer(tiny_config(tmp_path / str(keep), video, method="plnet", num_plane_sets=64,
                                      num_line_sets=32, keep_depth_spread=keep))
        batch = next(iter(trainer.make_loader(0, 0)))
        runs[keep] = (trainer, trainer.train_step(batch))
    pose = [{n: p.grad.clone() for n, p in t.model.pose.named_parameters() if p.grad is not None} for t, _ in runs.values()]
    assert pose[0] and all(torch.allclose(pose[0][n], pose[1][n], atol=1e-6, rtol=1e-4) for n in pose[0])
    assert 0 < runs[True][1]["spread_projection/removed"] <= 1 and "spread_projection/removed" not in runs[False][1]
    assert runs[False][1]["loss/L_pc"] == pytest.approx(runs[True][1]["loss/L_pc"])
    depth = [torch.cat([p.grad.flatten() for p in t.model.depth.parameters() if p.grad is not None]) for t, _ in runs.values()]
    assert not torch.allclose(depth[0], depth[1])


def test_keep_depth_spread_reaches_the_ablation_runs_and_their_folders(tmp_path):
    from plnet_plugin.experiments import ablation
    from plnet_plugin.experiments.budget import AblationBudget

    budget = AblationBudget(steps=7, keep_depth_spread=True)
    assert ablation.run_folder_name("l", 0, budget) == "l_seed0_keep-spread"
    assert ablation.run_folder_name("b", 0, budget) == "b_seed0"
    configs = {row: ablation.row_config(row, 0, budget, tmp_path, tmp_path / row, progress=False) for row in "bdl"}
    assert configs["d"].keep_depth_spread and configs["l"].keep_depth_spread and not configs["b"].keep_depth_spread
    assert not ablation.row_config("l", 0, AblationBudget(steps=7), tmp_path, tmp_path / "l", progress=False).keep_depth_spread


def test_the_slope_against_a_reference_is_the_power_between_the_two_depths():
    reference = torch.rand(2, 1, 6, 8, generator=torch.Generator().manual_seed(0)) * 4 + 0.5
    assert float(depth_contrast_to(3.0 * reference ** 0.4, reference)) == pytest.approx(0.4, abs=1e-5)
    assert float(depth_contrast_to(reference, reference)) == pytest.approx(1.0, abs=1e-6)


def test_against_a_reference_the_projection_keeps_the_slope_not_the_spread():
    net, image = small_depth_net(), torch.rand(1, 3, 12, 16)
    total, consistency, depth = losses(net, image)
    reference = torch.exp(torch.linspace(0.0, 1.0, 16)).view(1, 1, 1, 16).expand(1, 1, 12, 16).contiguous()
    g_pc, g_rest = grads(net, consistency), grads(net, total - consistency)
    g_slope = grads(net, depth_contrast_to(depth, reference))
    backward_keeping_spread(total, consistency, depth, list(net.parameters()), reference=reference)
    projected = torch.cat([p.grad.flatten() for p in net.parameters()]) - g_rest
    if float(g_pc @ g_slope) > 0:
        assert abs(float(projected @ g_slope)) < 1e-5 * float(g_pc.norm() * g_slope.norm())
    else:
        assert torch.allclose(projected, g_pc, atol=1e-7, rtol=1e-5)
