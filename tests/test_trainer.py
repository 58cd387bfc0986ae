"""The training loop: losses go down, exact resume, checkpoint errors, the non-finite guard."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from plnet_plugin.baseline.checkpoint import (
    CheckpointError,
    load_checkpoint,
    load_depth_model,
)
from plnet_plugin.baseline.config import TrainConfig
from plnet_plugin.baseline.hookspec import hookimpl
from plnet_plugin.baseline.pose import pose_scalars
from plnet_plugin.baseline.sampler import ResumableSampler
from plnet_plugin.baseline.trainer import NonFiniteLossError, Trainer

from tiny_run import FOCAL, HEIGHT, WIDTH, tiny_config, weights


def test_sampler_shards_cover_the_permutation_and_restart_mid_epoch():
    shards = [ResumableSampler(10, seed=3, rank=r, world_size=2) for r in range(2)]
    for s in shards:
        s.set_epoch(1)
    union = sorted(i for s in shards for i in s)
    assert union == list(range(10))
    full = list(shards[0])
    shards[0].set_epoch(1, start=3)
    assert list(shards[0]) == full[3:] and len(shards[0]) == 2
    shards[0].set_epoch(2)
    assert list(shards[0]) != full


def test_baseline_overfits_two_samples(tmp_path, video):
    cfg = tiny_config(tmp_path, video, max_steps=1, augment=False, lr=1e-3)
    trainer = Trainer(cfg)
    batch = next(iter(trainer.make_loader(0, 0)))
    first = trainer.train_step(batch)
    for _ in range(6):
        last = trainer.train_step(batch)
    assert set(first) >= {"loss", "loss/L_pe", "loss/L_ds"}
    assert last["loss/L_pe"] < 0.8 * first["loss/L_pe"]


def test_train_writes_logs_config_and_a_loadable_checkpoint(tmp_path, video):
    trainer = Trainer(tiny_config(tmp_path, video, max_steps=3, tensorboard=True))
    summary = trainer.train()
    run = Path(summary["out"])
    assert list((run / "tensorboard").glob("events.out.tfevents.*"))
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [1, 2, 3]
    assert all(np.isfinite(r["loss"]) and r["images_per_s"] > 0 for r in rows)
    assert TrainConfig.from_file(run / "config.yaml") == trainer.cfg
    ckpt = load_checkpoint(run / "checkpoints" / "last.pt")
    assert ckpt["step"] == 3 and ckpt["plugins"][0] == "baseline"
    model, config = load_depth_model(run / "checkpoints" / "last.pt")
    assert not model.training and (model.height, model.width) == (HEIGHT, WIDTH) and config == trainer.cfg
    K = torch.tensor([[FOCAL, 0, 31.5], [0, FOCAL, 31.5], [0, 0, 1]])[None]
    with torch.no_grad():
        depth = model(torch.rand(1, 3, HEIGHT, WIDTH), K)[0]["depth"]
        expected = trainer.model.depth.eval()(torch.rand(1, 3, HEIGHT, WIDTH).fill_(0.5), K)[0]["depth"]
        again = model(torch.full((1, 3, HEIGHT, WIDTH), 0.5), K)[0]["depth"]
    assert depth.shape == (1, 1, HEIGHT, WIDTH)
    torch.testing.assert_close(again, expected)


def test_resume_repeats_the_uninterrupted_run_exactly(tmp_path, video):
    straight = Trainer(tiny_config(tmp_path / "a", video, max_steps=4))
    assert straight.steps_per_epoch == 3  # 6 targets, batch 2: resume mid-epoch, then cross into epoch 1
    straight.train()
    first = Trainer(tiny_config(tmp_path / "b", video, max_steps=2))
    first.train()
    resumed = Trainer(tiny_config(tmp_path / "b", video, max_steps=4), resume="last")
    assert resumed.step == 2
    resumed.train()
    a, b = weights(straight.model), weights(resumed.model)
    assert a.keys() == b.keys()
    for key in a:
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, msg=key)
    sa, sb = straight.optimizer.state_dict()["state"], resumed.optimizer.state_dict()["state"]
    assert all(torch.equal(sa[i]["exp_avg_sq"], sb[i]["exp_avg_sq"]) for i in sa)


def test_corrupt_and_incompatible_checkpoints_are_clear_errors(tmp_path, video):
    trainer = Trainer(tiny_config(tmp_path, video, max_steps=1))
    trainer.train()
    last = trainer.ckpt_dir / "last.pt"
    with pytest.raises(CheckpointError, match="incompatible.*head"):
        Trainer(tiny_config(tmp_path, video, method="plnet", max_steps=2), resume="last")
    with pytest.raises(CheckpointError, match="not found"):
        Trainer(tiny_config(tmp_path, video), resume=tmp_path / "missing.pt")
    data = last.read_bytes()
    last.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupt"):
        Trainer(tiny_config(tmp_path, video), resume="last")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_depth_model(last)
    torch.save({"step": 1}, last)
    with pytest.raises(CheckpointError, match="lacks"):
        Trainer(tiny_config(tmp_path, video), resume="last")


class PoisonLoss:
    """A plugin whose extra term is NaN on chosen steps."""

    def __init__(self, bad_steps):
        self.bad_steps, self.calls = set(bad_steps), 0

    @hookimpl
    def plnet_extra_losses(self, outputs, batch, scale, config):
        self.calls += 1
        value = float("nan") if self.calls in self.bad_steps else 0.0
        return {"L_poison": outputs["depth"].sum() * 0 + value}


def test_nonfinite_loss_skips_the_step_and_stops_after_a_streak(tmp_path, video):
    poison = PoisonLoss(bad_steps={2})
    trainer = Trainer(tiny_config(tmp_path, video, max_steps=3), plugins=(poison,))
    batch = next(iter(trainer.make_loader(0, 0)))
    trainer.train_step(batch)
    before = weights(trainer.model)
    with pytest.warns(RuntimeWarning, match="non-finite loss"):
        scalars = trainer.train_step(batch)
    assert scalars["nonfinite_skipped"] == 1 and trainer.nonfinite_streak == 1
    for key, value in weights(trainer.model).items():
        assert torch.equal(value, before[key]), key
    trainer.train_step(batch)
    assert trainer.nonfinite_streak == 0 and trainer.nonfinite_total == 1

    always = PoisonLoss(bad_steps=range(1, 100))
    stopping = Trainer(tiny_config(tmp_path / "s", video, max_steps=10, max_nonfinite=3), plugins=(always,))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(NonFiniteLossError, match="3 consecutive"):
            stopping.train()


def test_init_starts_a_five_frame_run_from_three_frame_weights_with_a_fresh_optimiser(tmp_path, video):
    three = Trainer(tiny_config(tmp_path / "3f", video, max_steps=1))
    three.train()
    five = Trainer(tiny_config(tmp_path / "5f", video, frames=5, max_steps=1, init=str(three.ckpt_dir / "last.pt")))
    assert five.step == 0 and not five.optimizer.state_dict()["state"]
    for key, value in weights(three.model).items():
        assert torch.equal(weights(five.model)[key], value), key
    batch = next(iter(five.make_loader(0, 0)))
    assert batch["color"].shape[1] == 5
    five.train_step(batch)
    with pytest.raises(CheckpointError, match="head"):
        Trainer(tiny_config(tmp_path / "x", video, method="plnet", init=str(three.ckpt_dir / "last.pt")))


def test_worker_processes_do_not_change_the_run(tmp_path, video):
    """Augmentation is seeded per (seed, epoch, index) and prepare runs in the workers: same batches."""
    runs = []
    for workers in (0, 2):
        trainer = Trainer(tiny_config(tmp_path / f"w{workers}", video, max_steps=2, num_workers=workers, method="plnet",
                                      num_plane_sets=16, num_line_sets=8))
        trainer.train()
        runs.append(weights(trainer.model))
    for key, value in runs[0].items():
        assert torch.equal(value, runs[1][key]), key


def test_ground_truth_pose_replaces_the_pose_net_and_warps_the_target_back(tmp_path):
    """pose='gt': no pose net; the motion is P_f^-1 P_0 of the rendered cameras, including flipped
    samples, so warping a source with the true depth reproduces the target far better than no motion."""
    from plnet_plugin.baseline.photometric import photometric_error
    from plnet_plugin.baseline.view_synthesis import warp_source
    from plnet_plugin.data.synthetic.writer import write_synthetic_dataset

    write_synthetic_dataset(tmp_path / "synth", "train", scenes=1, frames=12, height=64, width=96, progress=False)
    cfg = tiny_config(tmp_path, tmp_path / "synth", width=96, frame_step=3, batch_size=6, pose="gt")
    trainer = Trainer(cfg)
    assert trainer.model.pose is None
    batch = trainer.to_device(next(iter(trainer.make_loader(0, 0))))
    assert batch["flipped"].any() and not batch["flipped"].all()  # both kinds of sample are checked
    total, _, outputs = trainer.compute_losses(batch)
    assert torch.isfinite(total)
    poses, K = outputs[0]["poses"], batch["K"]
    target, depth = batch["color"][:, 0], batch["depth_gt"]
    for f in range(poses.shape[1]):
        source = batch["color"][:, f + 1]
        warped, _ = warp_source(source, depth, poses[:, f], K)
        moved = photometric_error(warped, target).mean(dim=(1, 2, 3))
        still = photometric_error(source, target).mean(dim=(1, 2, 3))
        assert (moved < 0.6 * still).all(), (moved, still)
    with pytest.raises(ValueError, match="pose='gt'"):
        TrainConfig(dataset="nyu", pose="gt").resolve()


def test_ground_truth_depth_drives_the_warp_and_only_the_pose_net_learns(tmp_path):
    """depth='gt': the warp uses the rendered depth (not the depth net's), and the logged pose errors
    are those of the pose net's motion against the rendered cameras."""
    from plnet_plugin.baseline.view_synthesis import relative_motion
    from plnet_plugin.data.synthetic.writer import write_synthetic_dataset

    write_synthetic_dataset(tmp_path / "synth", "train", scenes=1, frames=12, height=64, width=96, progress=False,
                            camera="walk")
    cfg = tiny_config(tmp_path, tmp_path / "synth", width=96, frame_step=3, batch_size=2, depth="gt")
    trainer = Trainer(cfg)
    batch = trainer.to_device(next(iter(trainer.make_loader(0, 0))))
    _, _, outputs = trainer.compute_losses(batch)
    assert torch.equal(outputs[0]["depth"], batch["depth_gt"])
    assert not torch.equal(outputs[0]["head"]["depth"], batch["depth_gt"])
    scalars = trainer.train_step(next(iter(trainer.make_loader(0, 1))))
    assert {"pose/rot_err_deg", "pose/t_err_deg", "pose/t_scale"} <= set(scalars)
    true = relative_motion(batch["pose_gt"])
    exact = pose_scalars(batch["pose_gt"], true)
    assert exact["pose/rot_err_deg"] < 0.05 and exact["pose/t_err_deg"] < 0.05
    assert exact["pose/t_scale"] == pytest.approx(1.0, abs=1e-5)
    doubled = true.clone()
    doubled[..., :3, 3] *= 2
    assert pose_scalars(batch["pose_gt"], doubled)["pose/t_scale"] == pytest.approx(2.0, abs=1e-4)
    with pytest.raises(ValueError, match="depth='gt'"):
        TrainConfig(dataset="nyu", depth="gt").resolve()
    with pytest.raises(ValueError, match="nothing to learn"):
        TrainConfig(depth="gt", pose="gt").resolve()


@pytest.mark.parametrize("normalise", [True, False])
def test_normalised_warp_makes_the_photometric_loss_blind_to_the_depth_scale(tmp_path, normalise):
    """normalise_depth: the warp uses depth / mean(depth), so scaling the depth network's output by a
    constant leaves the photometric loss unchanged (the pose net's translation is in mean-depth
    units); without it the same scaling changes the warp and the loss."""
    from plnet_plugin.data.synthetic.writer import write_synthetic_dataset

    write_synthetic_dataset(tmp_path / "synth", "train", scenes=1, frames=12, height=64, width=96, progress=False,
                            camera="walk")
    cfg = tiny_config(tmp_path, tmp_path / "synth", width=96, frame_step=3, batch_size=2, normalise_depth=normalise)
    trainer = Trainer(cfg)
    trainer.model.eval()  # BatchNorm statistics must not move between the two forward passes
    batch = trainer.to_device(next(iter(trainer.make_loader(0, 0))))
    with torch.no_grad():
        _, plain, _ = trainer.compute_losses(batch)
        depth_forward = trainer.model.depth.forward

        def scaled(*args, **kwargs):
            out = depth_forward(*args, **kwargs)
            return {s: {**h, "depth": 7.0 * h["depth"]} for s, h in out.items()}

        trainer.model.depth.forward = scaled
        _, far, _ = trainer.compute_losses(batch)
    same = torch.allclose(plain["L_pe"], far["L_pe"], rtol=1e-5)
    assert same == normalise, (float(plain["L_pe"]), float(far["L_pe"]))


def test_plnet_train_without_data_renders_the_walking_camera_at_the_training_size(tmp_path, monkeypatch):
    """No --data: the synthetic train split is rendered once into $PLNET_CACHE at the run's own
    resolution with the walking camera, and read back from there."""
    from plnet_plugin.baseline import dataset as dataset_module

    monkeypatch.setenv("PLNET_CACHE", str(tmp_path / "cache"))
    monkeypatch.setitem(dataset_module.DEFAULT_SYNTHETIC, "scenes", 1)
    monkeypatch.setitem(dataset_module.DEFAULT_SYNTHETIC, "frames", 12)
    cfg = TrainConfig(method="baseline", height=32, width=64, frame_step=5, device="cpu").resolve()
    ds = dataset_module.build_dataset(cfg, None)
    root = tmp_path / "cache" / "synthetic" / "walk-32x64"
    meta = json.loads((root / "train" / "scene_0000" / "scene.json").read_text())
    assert (meta["camera"], meta["height"], meta["width"], meta["frames"]) == ("walk", 32, 64, 12)
    assert len(ds) == 2 and ds[0]["color"].shape == (3, 3, 32, 64)


def test_pose_refinement_warps_with_the_aligned_motion_and_teaches_it_to_the_pose_net(tmp_path):
    """pose_refine: the warp uses the pose net's motion after direct alignment on the current depth
    (here the rendered one), which is closer to the rendered motion than the untrained network's;
    L_pose trains the pose net towards it and no gradient reaches the refined motion. Off (0), the
    network's motion is used as it is and there is no L_pose."""
    from plnet_plugin.data.synthetic.writer import write_synthetic_dataset

    write_synthetic_dataset(tmp_path / "synth", "train", scenes=1, frames=12, height=64, width=96, progress=False,
                            camera="walk")
    cfg = tiny_config(tmp_path, tmp_path / "synth", width=96, frame_step=3, batch_size=2, depth="gt", pose_refine=5)
    trainer = Trainer(cfg)
    batch = trainer.to_device(next(iter(trainer.make_loader(0, 0))))
    _, terms, outputs = trainer.compute_losses(batch)
    used, network = outputs[0]["poses"], outputs[0]["network_poses"]
    assert not used.requires_grad and network.requires_grad
    net_errors = pose_scalars(batch["pose_gt"], network)
    used_errors = pose_scalars(batch["pose_gt"], used)
    # the walking camera barely turns: the translation's direction is what the network gets wrong
    assert used_errors["pose/t_err_deg"] < min(15.0, 0.25 * net_errors["pose/t_err_deg"]), (used_errors, net_errors)
    assert used_errors["pose/rot_err_deg"] < 0.4, used_errors
    terms["L_pose"].backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in trainer.model.pose.parameters())
    scalars = trainer.train_step(next(iter(trainer.make_loader(0, 1))))
    assert {"loss/L_pose", "pose/t_err_deg", "pose_net/t_err_deg"} <= set(scalars)

    plain = Trainer(tiny_config(tmp_path, tmp_path / "synth", width=96, frame_step=3, batch_size=2, depth="gt",
                                pose_refine=0, out=str(tmp_path / "plain")))
    _, terms, outputs = plain.compute_losses(batch)
    assert "L_pose" not in terms and "network_poses" not in outputs[0] and outputs[0]["poses"].requires_grad
    with pytest.raises(ValueError, match="pose_refine"):
        TrainConfig(pose_refine=-1).resolve()


def test_bounded_planar_head_stays_in_the_depth_range_and_old_stored_configs_load_unbounded(tmp_path):
    """planar_bounds maps the planar head's inverse depth into [1/max_depth, 1/min_depth]: a head
    whose coefficients are all zero predicts max_depth exactly (unbounded: 1 / 1e-7). It is off by
    default (the reference code), and a stored config that lacks it rebuilds the unbounded head it
    was trained with."""
    from plnet_plugin.baseline.checkpoint import save_checkpoint
    from plnet_plugin.baseline.model import build_depth_model
    from plnet_plugin.baseline.plugins import make_plugin_manager
    from plnet_plugin.head import PlanarHead

    assert TrainConfig().resolve().planar_bounds is False
    K = torch.tensor([[FOCAL, 0, 31.5], [0, FOCAL, 31.5], [0, 0, 1]])[None]
    image = torch.rand(1, 3, HEIGHT, WIDTH)
    depths = {}
    for bounds in (True, False):
        cfg = TrainConfig(height=HEIGHT, width=WIDTH, min_depth=0.5, max_depth=20.0,
                          planar_bounds=bounds).resolve()
        assert cfg.planar_bounds is bounds
        model = build_depth_model(cfg, make_plugin_manager(), pretrained=False).eval()
        (head,) = [m for m in model.modules() if isinstance(m, PlanarHead)]
        conv = head.conv[1]
        with torch.no_grad():
            conv.weight.zero_()
            conv.bias.zero_()
            depths[bounds] = model(image, K)[0]["depth"]
            conv.bias.fill_(50.0)  # a very near plane: the bound holds it at min_depth
            near = model(image, K)[0]["depth"]
        if bounds:
            torch.testing.assert_close(depths[True], torch.full_like(depths[True], 20.0), rtol=1e-5, atol=0)
            assert near.min() >= 0.5 - 1e-4 and near.max() < 0.6
    assert depths[False].min() > 1e6  # 1 / (0 + 1e-7)
    stored = cfg.to_dict()  # the unbounded run
    stored.pop("planar_bounds")
    payload = {"config": stored, "model": {f"depth.{k}": v for k, v in model.state_dict().items()}}
    loaded, config = load_depth_model(save_checkpoint(payload, tmp_path / "old.pt"))
    assert config.planar_bounds is False
    with torch.no_grad():
        assert loaded(image, K)[0]["depth"].min() < 0.5  # bias 50: unbounded, nearer than min_depth
