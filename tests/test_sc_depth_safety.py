"""The SC-Depth adapter reaches no further than it must: shims that undo, a ``torch.serialization``
guard, resumes that keep the adapter's settings, picklable systems, validation without labels."""

from __future__ import annotations

import argparse
import pickle

import pytest
import torch

pl = pytest.importorskip("pytorch_lightning")

from test_sc_depth_adapter import data, module, no_downloads, opts, trainer  # noqa: E402,F401  (fixtures)

from plnet_plugin.adapters import sc_depth as scd  # noqa: E402
from plnet_plugin.adapters.sc_depth import shims  # noqa: E402
from scd_standin import systems  # noqa: E402


def old_style_module() -> type:
    class OldStyle(pl.LightningModule):
        def validation_step(self, batch, batch_idx):
            return 1

        def validation_epoch_end(self, outputs):
            return None

    return OldStyle


def test_shims_undo_and_leave_classes_defined_before_them_alone():
    import lightning_fabric.loggers.csv_logs as csv_logs
    import pytorch_lightning.core.saving as saving
    from torchvision.models import resnet

    def library_state():
        return (hasattr(resnet, "model_urls"), hasattr(csv_logs._ExperimentWriter, "add_images"), saving.pl_load,
                vars(pl.LightningModule).get("__init_subclass__"))

    removed = scd.remove_compat_shims()                      # the test modules applied them at import
    try:
        assert {"Lightning 2 epoch-end hooks", "CSVLogger add_images"} <= set(removed)
        outside = library_state()
        assert not outside[1] and outside[3] is None
        before = old_style_module()
        with scd.compat_shims() as applied:
            assert set(applied) == set(removed)
            after = old_style_module()
            assert after.validation_epoch_end is None and "on_validation_epoch_end" in vars(after)
            assert callable(before.__dict__["validation_epoch_end"])       # defined before: untouched
            assert hasattr(resnet, "model_urls") and hasattr(csv_logs._ExperimentWriter, "add_images")
            assert saving.pl_load is not outside[2]
        assert library_state() == outside                    # everything as it was
        assert callable(after.__dict__["validation_epoch_end"]) and "on_validation_epoch_end" not in vars(after)
        assert scd.adapt_epoch_end_hooks(before) and before.validation_epoch_end is None   # on request
    finally:
        scd.apply_compat_shims()
        for cls in vars(systems).values():                    # the stand-in was adapted before the removal
            if isinstance(cls, type) and issubclass(cls, pl.LightningModule):
                scd.adapt_epoch_end_hooks(cls)


def test_lightning_loads_run_without_safe_globals_on_torch_that_lacks_it(tmp_path, monkeypatch):
    torch.save({"weights": torch.arange(3)}, tmp_path / "plain.pt")
    monkeypatch.delattr(torch.serialization, "safe_globals")        # torch 2.4
    load = shims._loading_with(lambda path: torch.load(path, weights_only=True), [argparse.Namespace])
    assert torch.equal(load(tmp_path / "plain.pt")["weights"], torch.arange(3))


def test_a_lightning_resume_with_other_prior_settings_is_refused_naming_both_values(data, tmp_path):  # noqa: F811
    torch.manual_seed(0)
    run = trainer(tmp_path, max_steps=1)
    run.fit(scd.with_priors(systems.SC_Depth, warmup=0, seed=3)(opts()), module(data))
    run.save_checkpoint(tmp_path / "last.ckpt")
    other = scd.with_priors(systems.SC_Depth, warmup=5, seed=3)(opts())
    with pytest.raises(ValueError, match=r"other settings: warmup: checkpoint 0 vs this run 5"):
        trainer(tmp_path, max_steps=2).fit(other, module(data), ckpt_path=tmp_path / "last.ckpt")
    same = trainer(tmp_path, max_steps=2)
    resumed = scd.with_priors(systems.SC_Depth, warmup=0, seed=3)(opts())
    same.fit(resumed, module(data), ckpt_path=tmp_path / "last.ckpt")
    assert same.global_step == 2
    loaded = scd.with_priors(systems.SC_Depth, warmup=5).load_from_checkpoint(tmp_path / "last.ckpt")   # to predict
    assert loaded.plnet_priors.warmup_steps == 5


def test_a_checkpoint_that_stores_no_line_sides_resumes_only_as_both_sides():
    from plnet_plugin.adapters.sc_depth.system import check_resumed_settings

    stored = {"warmup": 0}
    check_resumed_settings(stored, {"warmup": 0, "line_sides": "both"}, "SC_Depth")
    with pytest.raises(ValueError, match=r"line_sides: checkpoint 'both' vs this run 'split'"):
        check_resumed_settings(stored, {"warmup": 0, "line_sides": "split"}, "SC_Depth")


def test_a_priors_system_pickles_for_ddp_spawn_and_a_plnet_one_names_ddp():
    torch.manual_seed(0)
    system = scd.with_priors(systems.SC_Depth, seed=7, warmup=3)(opts())
    copy = pickle.loads(pickle.dumps(system))
    assert type(copy).__name__ == "SC_DepthWithPriors" and isinstance(copy, systems.SC_Depth)
    assert copy.plnet_priors.warmup_steps == 3
    sided = pickle.loads(pickle.dumps(scd.with_priors(systems.SC_Depth, line_sides="split")(opts())))
    assert sided.plnet_priors.line_sides == "split"
    state, again = system.state_dict(), copy.state_dict()
    assert state.keys() == again.keys() and all(torch.equal(state[k], again[k]) for k in state)
    planar = scd.with_priors(systems.SC_Depth, method="plnet")(opts())
    with pytest.raises(pickle.PicklingError, match="strategy='ddp_spawn' pickles it: use strategy='ddp'"):
        pickle.dumps(planar)


def test_validation_samples_carry_no_label_maps(data):  # noqa: F811
    dm = module(data, val_mode="photo")
    dm.setup()
    assert "plane_labels" in dm.train_dataset.dataset[0]
    sample = dm.val_dataset.dataset[0]
    assert "plane_labels" not in sample and "line_labels" not in sample
    assert dm.val_dataset[0][-1] == {}
