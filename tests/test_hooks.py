"""The trainer calls its hooks in the documented order with the documented arguments."""

from __future__ import annotations

import pytest
import torch
from tiny_run import HEIGHT, WIDTH, tiny_config

from plnet_plugin.baseline import hookspec
from plnet_plugin.baseline.hookspec import hookimpl
from plnet_plugin.baseline.plugins import PrepareSample, make_plugin_manager
from plnet_plugin.baseline.trainer import Trainer


class Recorder:
    """Records every hook call; defers every firstresult hook to the baseline."""

    def __init__(self):
        self.calls: list[tuple[str, dict]] = []

    def _record(self, name, **kwargs):
        self.calls.append((name, kwargs))

    @hookimpl
    def plnet_prepare_sample(self, sample, config):
        self._record("plnet_prepare_sample", sample=dict(sample), config=config)
        sample["recorder_mark"] = torch.ones(HEIGHT, WIDTH, dtype=torch.int64)

    @hookimpl
    def plnet_on_batch(self, batch, config, generator):
        self._record("plnet_on_batch", batch=batch, generator=generator)

    @hookimpl
    def plnet_make_depth_head(self, in_channels, scale, config):
        self._record("plnet_make_depth_head", in_channels=in_channels, scale=scale)

    @hookimpl
    def plnet_after_geometry(self, outputs, batch, scale, config):
        self._record("plnet_after_geometry", outputs=dict(outputs), scale=scale)

    @hookimpl
    def plnet_photometric_loss(self, target, warped, sources, scale, config):
        self._record("plnet_photometric_loss", target=target, warped=warped, sources=sources)

    @hookimpl
    def plnet_smoothness_loss(self, head, image, scale, config):
        self._record("plnet_smoothness_loss", head=head, image=image)

    @hookimpl
    def plnet_extra_losses(self, outputs, batch, scale, config):
        self._record("plnet_extra_losses", scale=scale)
        return {"L_recorded": outputs["depth"].mean() * 0.0}

    @hookimpl
    def plnet_log(self, step, scalars, images, config):
        self._record("plnet_log", step=step, scalars=dict(scalars), images=images)


def test_every_hook_has_a_docstring_and_the_project_name():
    specs = [getattr(hookspec, n) for n in dir(hookspec) if n.startswith("plnet_")]
    assert len(specs) == 8
    for spec in specs:
        assert spec.__doc__ and "Args:" in spec.__doc__, spec.__name__
        assert hasattr(spec, "plnet_plugin_spec"), spec.__name__


def test_hooks_are_called_in_order_with_their_arguments(tmp_path, video):
    recorder = Recorder()
    trainer = Trainer(tiny_config(tmp_path, video, max_steps=2, scales=[0, 1], log_every=1), plugins=(recorder,))
    build = [(n, kw) for n, kw in recorder.calls]
    assert [n for n, _ in build] == ["plnet_make_depth_head"] * 2
    assert [(kw["in_channels"], kw["scale"]) for _, kw in build] == [(16, 0), (32, 1)]
    recorder.calls.clear()
    trainer.train()
    names = [n for n, _ in recorder.calls]
    per_scale = ["plnet_after_geometry", "plnet_photometric_loss", "plnet_smoothness_loss", "plnet_extra_losses"]
    step = ["plnet_prepare_sample"] * 2 + ["plnet_on_batch"] + per_scale * 2 + ["plnet_log"]
    assert names == step * 2

    prepared = recorder.calls[0][1]["sample"]
    assert prepared["color"].shape == (3, 3, HEIGHT, WIDTH) and "color_aug" not in prepared  # before augmentation
    on_batch = dict(recorder.calls[2][1])
    assert on_batch["batch"]["color"].shape == (2, 3, 3, HEIGHT, WIDTH)
    assert on_batch["batch"]["recorder_mark"].shape == (2, HEIGHT, WIDTH)  # prepared maps reach the batch
    assert on_batch["generator"] is trainer.generator
    geometry = recorder.calls[3][1]
    assert geometry["scale"] == 0
    outputs = geometry["outputs"]
    assert set(outputs) >= {"head", "depth", "rays", "points", "warped", "poses", "K"}
    assert outputs["warped"].shape == (2, 2, 3, HEIGHT, WIDTH) and outputs["poses"].shape == (2, 2, 4, 4)
    torch.testing.assert_close(outputs["points"], outputs["depth"] * outputs["rays"])
    coarse = recorder.calls[7][1]
    assert coarse["scale"] == 1 and coarse["outputs"]["head"]["depth"].shape == (2, 1, HEIGHT // 2, WIDTH // 2)
    assert coarse["outputs"]["depth"].shape == (2, 1, HEIGHT, WIDTH)  # upsampled for view synthesis
    smooth = recorder.calls[9][1]
    assert smooth["image"].shape == (2, 3, HEIGHT // 2, WIDTH // 2)
    log = recorder.calls[len(step) - 1][1]
    assert log["step"] == 1 and {"loss", "loss/L_pe", "loss/L_ds", "loss/L_recorded", "lr"} <= set(log["scalars"])
    assert log["images"]["depth"].shape == (2, 1, HEIGHT, WIDTH)


class ConstantPhotometric:
    @hookimpl
    def plnet_photometric_loss(self, target, warped, sources, scale, config):
        return {"L_const": (warped - target.unsqueeze(1)).abs().mean() * 0 + 7.0}


def test_a_firstresult_plugin_replaces_the_baseline_term(tmp_path, video):
    trainer = Trainer(tiny_config(tmp_path, video, smoothness="none"), plugins=(ConstantPhotometric(),))
    batch = trainer.to_device(next(iter(trainer.make_loader(0, 0))))
    total, terms, _ = trainer.compute_losses(batch)
    assert set(terms) == {"L_const"} and float(total.detach()) == 7.0


def test_plugin_loading_errors_are_clear():
    with pytest.raises(ValueError, match="cannot be imported"):
        make_plugin_manager(["no_such_module_for_plnet"], entry_points=False)

    class Bogus:
        @hookimpl
        def plnet_not_a_hook(self):
            return None

    with pytest.raises(ValueError, match="unknown hook"):
        make_plugin_manager([Bogus()], entry_points=False)
    pm = make_plugin_manager(["plnet_plugin.adapters.plnet"], entry_points=False)
    assert pm.has_plugin("plnet_plugin.adapters.plnet")


def test_prepare_callable_pickles_and_rebuilds_its_plugins():
    import pickle

    from plnet_plugin.baseline.config import TrainConfig

    cfg = TrainConfig(method="plnet", w_pc=0.0, w_lc=0.0).resolve()
    prepare = pickle.loads(pickle.dumps(PrepareSample(cfg, make_plugin_manager(), plugins=["plnet_plugin.adapters.plnet"])))
    sample = {"color": torch.rand(3, 3, 8, 8)}
    prepare(sample)  # no prior terms: the adapter adds nothing
    assert set(sample) == {"color"}
