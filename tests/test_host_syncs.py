"""The training step reads the device back once: a counter around every tensor-to-host call made
from the package's own code reads one (the loss, its terms and the finite flag, together) on an
unlogged step, for the baseline with direct alignment and for PLNet with its keysets; with CUDA,
torch's sync debug mode counts the synchronisations themselves."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch
from tiny_run import tiny_config

from plnet_plugin.baseline.trainer import Trainer

PACKAGE = str(Path(__file__).resolve().parents[1] / "plnet_plugin")
#: the ways a tensor's values reach Python
HOST_READS = ("item", "tolist", "cpu", "numpy", "__float__", "__int__", "__bool__", "__index__")


def count_host_reads(monkeypatch, host_side: torch.Tensor) -> list[tuple[str, str]]:
    """Where the package's code reads a tensor's values on the host from now on: a list of
    (method, file:line). Reads by torch itself (the optimiser's CPU step counters), by the tests,
    and of ``host_side`` (the batch's ``offsets``, which the trainer leaves on the host) do not
    count."""
    calls: list[tuple[str, str]] = []
    host_storage = host_side.untyped_storage().data_ptr()
    for name in HOST_READS:
        original = getattr(torch.Tensor, name)

        def counted(self, *args, _original=original, _name=name, **kwargs):
            caller = sys._getframe(1)
            if (caller.f_code.co_filename.startswith(PACKAGE)
                    and self.untyped_storage().data_ptr() != host_storage):
                calls.append((_name, f"{Path(caller.f_code.co_filename).name}:{caller.f_lineno}"))
            return _original(self, *args, **kwargs)

        monkeypatch.setattr(torch.Tensor, name, counted)
    return calls


@pytest.mark.parametrize("method, options", [
    ("baseline", {"pose_refine": 5}),
    ("plnet", {"num_plane_sets": 64, "num_line_sets": 32}),
    ("plnet", {"num_plane_sets": 64, "num_line_sets": 32, "keep_depth_spread": True}),
])
def test_an_unlogged_step_reads_the_device_back_once(tmp_path, video, method, options, monkeypatch):
    trainer = Trainer(tiny_config(tmp_path, video, method=method, **options))
    batch = next(iter(trainer.make_loader(0, 0)))
    trainer.train_step(batch, log=False)  # warm-up: lazy initialisation may read values once
    calls = count_host_reads(monkeypatch, batch["offsets"])
    scalars = trainer.train_step(batch, log=False)
    # on the CPU the keyset sort reads the labels' range and sorts them in NumPy (host memory, no
    # device to wait for); on an accelerator that branch is not taken (the CUDA test below)
    device_reads = [(name, where) for name, where in calls if not where.startswith("sampling.py")]
    assert [name for name, _ in device_reads] == ["tolist"], calls
    assert "loss/L_pe" in scalars and "nonfinite_skipped" not in scalars
    calls.clear()
    logged = trainer.train_step(batch)
    assert len(calls) > 1 and "nonfinite_skipped" in logged
    if method == "baseline":
        assert {"pose_refine/failed", "pose_refine/accepted"} <= set(logged) and logged["pose_refine/failed"] == 0
    assert ("spread_projection/removed" in logged) == bool(options.get("keep_depth_spread"))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_an_unlogged_cuda_step_synchronises_once(tmp_path, video):
    trainer = Trainer(tiny_config(tmp_path, video, method="plnet", device="cuda", num_plane_sets=64,
                                  num_line_sets=32, pose_refine=5))
    batch = next(iter(trainer.make_loader(0, 0)))
    trainer.train_step(batch, log=False)
    torch.cuda.synchronize()
    torch.cuda.set_sync_debug_mode("warn")
    try:
        with pytest.warns(UserWarning, match="synchroniz") as record:
            trainer.train_step(batch, log=False)
    finally:
        torch.cuda.set_sync_debug_mode("default")
    assert len([w for w in record if "synchroniz" in str(w.message)]) == 1, [str(w.message) for w in record]
