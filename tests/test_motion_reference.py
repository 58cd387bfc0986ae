"""``--motion-from``: a frozen trained run gives the warp its motion, whatever the run's own depth."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from tiny_run import tiny_config, weights

from plnet_plugin.baseline import checkpoint, initialisation, motion_reference
from plnet_plugin.baseline.checkpoint import CheckpointError, save_weights
from plnet_plugin.baseline.config import TrainConfig
from plnet_plugin.baseline.trainer import Trainer
from plnet_plugin.experiments import ablation
from plnet_plugin.experiments.budget import AblationBudget


@pytest.fixture(scope="module")
def reference(tmp_path_factory, video) -> Path:
    """A baseline run of 2 steps with the pose network; its training checkpoint."""
    trainer = Trainer(tiny_config(tmp_path_factory.mktemp("reference"), video, max_steps=2, seed=5))
    trainer.train()
    return trainer.ckpt_dir / "last.pt"


def warp_motion(trainer: Trainer, batch: dict) -> torch.Tensor:
    _, terms, outputs = trainer.compute_losses(trainer.to_device(batch))
    assert "L_pose" in terms
    return outputs[0]["poses"]


def test_the_warp_takes_the_reference_motion_whatever_the_run_depth(tmp_path, video, reference):
    runs = [Trainer(tiny_config(tmp_path / f"s{seed}", video, seed=seed, pose_refine=2, motion_from=str(reference)))
            for seed in (0, 1)]
    batch = next(iter(runs[0].make_loader(0, 0)))
    depths = [run.compute_losses(run.to_device(batch))[2][0]["depth"] for run in runs]
    assert not torch.allclose(depths[0], depths[1])
    motions = [warp_motion(run, batch) for run in runs]
    assert torch.equal(motions[0], motions[1])
    on_device = runs[0].to_device(batch)
    expected = runs[0].motion_reference.motion(on_device["color"], on_device["K"].float(), batch["offsets"][0].tolist())
    assert torch.equal(motions[0], expected)
    own = [Trainer(tiny_config(tmp_path / f"own{seed}", video, seed=seed, pose_refine=2))
           for seed in (0, 1)]
    assert not torch.allclose(warp_motion(own[0], batch), warp_motion(own[1], batch))


def test_training_moves_the_run_and_its_pose_network_but_not_the_reference(tmp_path, video, reference):
    run = Trainer(tiny_config(tmp_path, video, pose_refine=1, motion_from=str(reference)))
    frozen, start = weights(run.motion_reference.model), weights(run.model)
    scalars = run.train_step(next(iter(run.make_loader(0, 0))))
    assert scalars["loss/L_pose"] > 0
    assert all(torch.equal(v, frozen[k]) for k, v in weights(run.motion_reference.model).items())
    moved = {k for k, v in weights(run.model).items() if not torch.equal(v, start[k])}
    assert any(k.startswith("pose.") for k in moved) and any(k.startswith("depth.") for k in moved)


def test_the_reference_file_is_read_once(tmp_path, video, reference, monkeypatch):
    reads = []
    real = checkpoint.load_checkpoint

    def counted(path, *args, **kwargs):
        reads.append(Path(path))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(checkpoint, "load_checkpoint", counted)
    for module in (motion_reference, initialisation):
        monkeypatch.setattr(module, "load_checkpoint", counted)
    run = Trainer(tiny_config(tmp_path, video, pose_refine=1, motion_from=str(reference)))
    assert reads.count(reference) == 1
    stored = real(reference)["model"]
    assert all(torch.equal(v, stored[k]) for k, v in run.motion_reference.model.state_dict().items())


def test_depth_weights_need_the_pose_network_beside_them(tmp_path, video, reference):
    model_pt = save_weights(reference, tmp_path / "model.pt")
    with pytest.raises(CheckpointError, match="pose.pt"):
        Trainer(tiny_config(tmp_path / "a", video, motion_from=str(model_pt)))
    save_weights(reference, tmp_path / "pose.pt", part="pose")
    run = Trainer(tiny_config(tmp_path / "b", video, motion_from=str(model_pt)))
    stored = torch.load(reference, weights_only=True)["model"]
    assert all(torch.equal(v, stored[k]) for k, v in run.motion_reference.model.state_dict().items())


def test_a_reference_whose_motion_is_in_another_length_unit_is_refused(tmp_path, video, reference):
    with pytest.raises(CheckpointError, match="normalise_depth"):
        Trainer(tiny_config(tmp_path, video, motion_from=str(reference), normalise_depth=False))


def test_motion_from_needs_the_pose_network(tmp_path):
    with pytest.raises(ValueError, match="motion_from"):
        TrainConfig(pose="gt", motion_from=str(tmp_path / "x.pt")).resolve()
    with pytest.raises(ValueError, match="motion_row"):
        AblationBudget(pose="gt", motion_row="b")


def test_ablation_rows_warped_with_a_reference_say_so_in_their_config(tmp_path):
    budget = AblationBudget(steps=7, motion_row="b")
    config = ablation.row_config("l", 0, budget, tmp_path, tmp_path / "l", progress=False, motion_from=tmp_path / "m.pt")
    assert config.motion_from == str(tmp_path / "m.pt")
    assert ablation.row_config("l", 0, budget, tmp_path, tmp_path / "l", progress=False).motion_from is None


def test_keep_depth_spread_against_the_reference_keeps_the_slope_on_its_depth(tmp_path, video, reference, monkeypatch):
    """spread_reference='motion': the projection gets the reference's depth, of the run's depth's
    shape; with 'own' it gets none."""
    import plnet_plugin.baseline.trainer as trainer_module

    seen = []
    original = trainer_module.backward_keeping_spread

    def spy(total, consistency, depth, params, scale, reference):
        seen.append((depth.shape, None if reference is None else reference.shape))
        return original(total, consistency, depth, params, scale, reference)

    removed = {}
    for kept in ("own", "motion"):
        run = Trainer(tiny_config(tmp_path / kept, video, method="plnet", num_plane_sets=32, num_line_sets=16,
                                  pose_refine=1, motion_from=str(reference), keep_depth_spread=True,
                                  spread_reference=kept))
        batch = next(iter(run.make_loader(0, 0)))
        with monkeypatch.context() as patch:
            patch.setattr(trainer_module, "backward_keeping_spread", spy)
            removed[kept] = run.train_step(batch)["spread_projection/removed"]
    assert seen[0][1] is None and seen[1][1] == seen[1][0]
    assert all(0 <= share <= 1 for share in removed.values())
    with pytest.raises(ValueError, match="spread_reference"):
        TrainConfig(method="plnet", keep_depth_spread=True, spread_reference="motion").resolve()
