"""The PLNet adapter, loaded through the entry point: planar head, L_cos, L_pc, L_lc, ablation flags."""

from __future__ import annotations

import pytest
import torch
from tiny_run import tiny_config

from plnet_plugin.baseline.config import TrainConfig
from plnet_plugin.baseline.plugins import make_plugin_manager, plugin_names
from plnet_plugin.baseline.trainer import Trainer
from plnet_plugin.head import PlanarHead


def test_adapter_is_registered_by_the_entry_point_group():
    pm = make_plugin_manager()
    assert "plnet" in plugin_names(pm)
    assert plugin_names(make_plugin_manager(entry_points=False)) == ["baseline"]


def test_plnet_run_uses_the_planar_head_and_lowers_its_loss(tmp_path, video):
    cfg = tiny_config(tmp_path, video, method="plnet", augment=False, lr=1e-3, num_plane_sets=64, num_line_sets=32)
    trainer = Trainer(cfg)
    assert isinstance(trainer.model.depth.decoder.heads["0"], PlanarHead)
    batch = next(iter(trainer.make_loader(0, 0)))
    assert batch["plane_labels"].shape == (2, 64, 64) and int(batch["plane_labels"].max()) > 0
    first = trainer.train_step(batch)
    assert set(first) >= {"loss/L_pe", "loss/L_cos", "loss/L_pc", "loss/L_lc"}
    assert first["loss/L_pc"] > 0
    for _ in range(5):
        last = trainer.train_step(batch)
    assert last["loss"] < 0.8 * first["loss"]


@pytest.mark.parametrize(
    "flags, terms",
    [
        ({"method": "baseline", "smoothness": "none"}, {"L_pe"}),  # Tab. 3 (a)
        ({"method": "baseline", "photometric": "sum", "w_pc": 2.0}, {"L_pe", "L_ds", "L_pc"}),  # (c)
        ({"method": "baseline", "photometric": "sum", "w_pc": 2.0, "w_lc": 0.5}, {"L_pe", "L_ds", "L_pc", "L_lc"}),  # (d)
        ({"method": "plnet", "smoothness": "none", "w_pc": 0, "w_lc": 0}, {"L_pe"}),  # (e)
        ({"method": "plnet", "w_pc": 0}, {"L_pe", "L_cos", "L_lc"}),  # (j)
    ],
)
def test_ablation_rows_select_exactly_their_terms(tmp_path, video, flags, terms):
    cfg = tiny_config(tmp_path, video, num_plane_sets=16, num_line_sets=8, **flags)
    trainer = Trainer(cfg)
    batch = trainer.to_device(next(iter(trainer.make_loader(0, 0))))
    trainer.pm.hook.plnet_on_batch(batch=batch, config=trainer.cfg, generator=trainer.generator)
    _, got, _ = trainer.compute_losses(batch)
    assert set(got) == terms
    head_type = PlanarHead if trainer.cfg.head == "planar" else torch.nn.Module
    assert isinstance(trainer.model.depth.decoder.heads["0"], head_type)
    assert ("plane_labels" in batch) == bool(trainer.cfg.w_pc or trainer.cfg.w_lc)


def test_prior_warmup_ramps_the_consistency_terms_only(tmp_path, video):
    cfg = tiny_config(tmp_path, video, method="plnet", augment=False, num_plane_sets=32, num_line_sets=16,
                      prior_warmup=4)
    trainer = Trainer(cfg)
    batch = trainer.to_device(next(iter(trainer.make_loader(0, 0))))
    trainer.pm.hook.plnet_on_batch(batch=batch, config=trainer.cfg, generator=trainer.generator)
    terms = {}
    for step in (0, 1, 4, 9):  # the same batch and keysets at several points of the schedule
        trainer.step = step
        with torch.no_grad():
            terms[step] = {name: float(value) for name, value in trainer.compute_losses(batch)[1].items()}
    full = terms[4]
    assert full["L_pc"] > 0 and full["L_lc"] > 0
    for name in ("L_pc", "L_lc"):
        assert terms[0][name] == 0.0
        assert terms[1][name] == pytest.approx(full[name] / 4, rel=1e-5)
        assert terms[9][name] == pytest.approx(full[name], rel=1e-5)
    for name in ("L_pe", "L_cos"):
        assert terms[0][name] == pytest.approx(full[name], rel=1e-5) == pytest.approx(terms[9][name], rel=1e-5)
    with pytest.raises(ValueError, match="prior_warmup"):
        TrainConfig(prior_warmup=-1).resolve()


def test_planar_smoothness_needs_the_planar_head(tmp_path, video):
    cfg = tiny_config(tmp_path, video, method="baseline", smoothness="planar")
    trainer = Trainer(cfg)
    with pytest.raises(ValueError, match="needs the planar head"):
        trainer.train_step(next(iter(trainer.make_loader(0, 0))))


def test_planar_head_without_the_adapter_is_a_clear_error(tmp_path, video):
    cfg = tiny_config(tmp_path, video, method="plnet", entry_points=False)
    with pytest.raises(ValueError, match="no plugin builds a depth head of type head='planar'"):
        Trainer(cfg)


def test_method_presets_resolve_to_the_paper_values():
    plnet = TrainConfig(method="plnet").resolve()
    assert (plnet.head, plnet.smoothness, plnet.w_smooth, plnet.w_pc, plnet.w_lc, plnet.photometric) == (
        "planar", "planar", 0.2, 2.0, 0.5, "sum",
    )
    assert (plnet.num_plane_sets, plnet.num_line_sets, plnet.scales) == (512, 128, [0])
    override = TrainConfig(method="plnet", w_lc=0.0).resolve()
    assert override.w_lc == 0.0 and override.w_pc == 2.0


def test_gt_prior_labels_example_plugin_replaces_the_pseudo_labels(tmp_path, monkeypatch):
    """examples/gt_prior_labels.py, registered like ``--plugin gt_prior_labels``, runs before the
    adapter: the sampled sets then come from the rendered plane ids and 3-D segments."""
    from pathlib import Path

    from plnet_plugin.data import SyntheticIndoor, write_synthetic_dataset

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "examples"))
    write_synthetic_dataset(tmp_path, "train", scenes=1, frames=12, height=48, width=64, progress=False)
    config = TrainConfig(method="plnet", data=str(tmp_path), height=64, width=64).resolve()
    sample = SyntheticIndoor(tmp_path, "train", height=48, width=64, frames=3, frame_step=2)[4]
    for pm, expected in ((make_plugin_manager(), None), (make_plugin_manager(["gt_prior_labels"]), sample)):
        prepared = dict(sample)
        pm.hook.plnet_prepare_sample(sample=prepared, config=config)
        if expected is None:  # the adapter alone: superpixels and LSD, not the ground truth
            assert not torch.equal(prepared["plane_labels"], sample["plane_gt"])
        else:
            assert torch.equal(prepared["plane_labels"], sample["plane_gt"])
            assert torch.equal(prepared["line_labels"], sample["line_gt"])
    with pytest.raises(ValueError, match="plane_gt"):
        make_plugin_manager(["gt_prior_labels"]).hook.plnet_prepare_sample(sample={"color": None}, config=config)


@pytest.mark.parametrize(
    "flags",
    [
        {"method": "plnet", "scales": [0, 1], "prior_warmup": 4},
        {"method": "baseline", "photometric": "sum", "scales": [0, 1, 2], "w_pc": 2.0, "w_lc": 0.5},
    ],
)
def test_trainer_terms_equal_the_loss_functions_called_directly(tmp_path, video, flags):
    """The bundled trainer's prior and smoothness terms on a fixed batch, recomputed from the loss
    functions: w / 2**s per scale for the smoothness, the warm-up factor on L_pc and L_lc, the
    keysets drawn plane first from the trainer's generator, and the mean over the scales."""
    from plnet_plugin.losses.line import line_consistency
    from plnet_plugin.losses.plane import plane_consistency
    from plnet_plugin.losses.smoothness import disparity_smoothness, planar_smoothness
    from plnet_plugin.sampling import sample_point_sets

    cfg = tiny_config(tmp_path, video, augment=False, num_plane_sets=64, num_line_sets=32, **flags)
    trainer = Trainer(cfg)
    trainer.step = 2
    batch = trainer.to_device(next(iter(trainer.make_loader(0, 0))))
    generator = torch.Generator().set_state(trainer.generator.get_state())
    trainer.pm.hook.plnet_on_batch(batch=batch, config=trainer.cfg, generator=trainer.generator)
    with torch.no_grad():
        _, terms, outputs = trainer.compute_losses(batch)
        plane_sets = sample_point_sets(batch["plane_labels"], 64, 4, generator=generator)
        line_sets = sample_point_sets(batch["line_labels"], 32, 3, generator=generator)
        ramp = min(1.0, 2 / trainer.cfg.prior_warmup) if trainer.cfg.prior_warmup else 1.0
        expected = {"L_pc": 0.0, "L_lc": 0.0, "L_smooth": 0.0}
        scales = trainer.cfg.scales
        for s in scales:
            head, points = outputs[s]["head"], outputs[s]["points"]
            image = torch.nn.functional.interpolate(batch["color"][:, 0], head["disp"].shape[-2:], mode="area")
            smooth = (planar_smoothness(head["coeff"], image) if trainer.cfg.smoothness == "planar"
                      else disparity_smoothness(head["disp"], image))
            expected["L_smooth"] += trainer.cfg.w_smooth / 2**s * smooth / len(scales)
            expected["L_pc"] += ramp * 2.0 * plane_consistency(points, keysets=plane_sets) / len(scales)
            expected["L_lc"] += ramp * 0.5 * line_consistency(points, keysets=line_sets) / len(scales)
    smooth_name = "L_cos" if trainer.cfg.smoothness == "planar" else "L_ds"
    assert ramp == (0.5 if trainer.cfg.prior_warmup else 1.0)
    assert set(terms) == {"L_pe", smooth_name, "L_pc", "L_lc"}
    for name, value in expected.items():
        got = terms[smooth_name if name == "L_smooth" else name]
        assert float(value) > 0
        torch.testing.assert_close(got, value, rtol=1e-6, atol=0)
