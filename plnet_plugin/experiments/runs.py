"""One experiment run: its data, its training config, the run cache, and its evaluation.

A finished run's folder holds ``model.pt`` (the depth network's weights and config, no optimiser
state) and ``done.json``, the config it was trained with (less :data:`DISPLAY_FIELDS`).
:func:`train_run` keeps a finished run whose ``done.json`` equals the config asked for (``epochs``
aside when ``max_steps`` sets the run's length), resumes an interrupted one of the same config and trains anything else afresh, so an interrupted
experiment continues where it stopped and several processes can share one ``--work`` folder
(each with other ``--rows`` or ``--seeds``), the last one evaluating everything.

The budget arguments are an :class:`~plnet_plugin.experiments.budget.AblationBudget` or a
:class:`~plnet_plugin.experiments.budget.DemoBudget`.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
from pathlib import Path

import torch

#: TrainConfig fields that do not change what a run computes (ignored when reusing a finished run)
DISPLAY_FIELDS = ("progress", "log_every", "tensorboard", "save_every")


def prepare_data(root: str | Path, budget, progress: bool = True) -> Path:
    """Render the synthetic train and test splits into ``root`` (kept when already complete)."""
    from plnet_plugin.data.synthetic.writer import write_synthetic_dataset

    root = Path(root)
    for split, scenes, frames in (("train", budget.train_scenes, budget.train_frames),
                                  ("test", budget.test_scenes, budget.test_frames)):
        write_synthetic_dataset(root, split, scenes=scenes, frames=frames, height=budget.height, width=budget.width,
                                seed=budget.data_seed, camera=budget.camera, progress=progress)
    return root


def train_config(overrides: dict, seed: int, budget, data: Path, out: Path, progress: bool = True,
                 method: str = "plnet", prior_warmup: int = 0, plugins: tuple[str, ...] = ()):
    """The resolved TrainConfig of one run: ``method``'s preset, the budget, then ``overrides``;
    then, from the budget, ``planar_param``, ``planar_bounds`` and ``planar_init_depth`` when the
    head is the planar head (the last two only for a head of coefficients), ``disparity_range`` as the depth range of the sigmoid disparity head
    or of the bounded planar head (a ``"disparity"`` planar head is always bounded), and ``prior_warmup`` when the run has L_pc or L_lc. ``plugins`` are registered
    in the run."""
    from plnet_plugin.baseline.config import TrainConfig
    from plnet_plugin.experiments.budget import training_values

    values = {**training_values(budget), "method": method, "data": str(data), "out": str(out), "seed": seed,
              "progress": progress, "plugins": list(plugins)}
    values.update(overrides)
    config = TrainConfig(**values).resolve()
    if config.head == "planar":
        own_init = budget.planar_param == "disparity"
        config = dataclasses.replace(config, planar_param=budget.planar_param,
                                     planar_bounds=budget.planar_bounds and not own_init,
                                     planar_init_depth=None if own_init else budget.planar_init_depth)
    if config.head == "disparity" or config.planar_bounds or config.planar_param == "disparity":
        low, high = budget.disparity_range
        config = dataclasses.replace(config, min_depth=low, max_depth=high).resolve()
    config = dataclasses.replace(config, prior_warmup=prior_warmup if config.w_pc or config.w_lc else 0).resolve()
    return config


def run_identity(config) -> dict:
    """What identifies a run in the cache: its config less :data:`DISPLAY_FIELDS`."""
    return {k: v for k, v in config.to_dict().items() if k not in DISPLAY_FIELDS}


def _computed(identity: dict) -> dict:
    """The part of a run identity that changes what is trained: ``epochs`` only where no
    ``max_steps`` sets the length of the run."""
    return {k: v for k, v in identity.items() if k != "epochs" or identity.get("max_steps") is None}


def train_run(config) -> Path:
    """Train one config, or keep a finished run of the same config; returns its weights file.

    A finished run keeps ``model.pt`` (:func:`~plnet_plugin.baseline.checkpoint.save_weights`:
    the depth network and the config) and ``done.json``; its training checkpoints are deleted. A
    run folder whose ``done.json`` records another config is trained afresh, and one interrupted
    while training with this config (``config.yaml`` matches) is resumed from ``last.pt``. Each
    case is said in one line on stderr.
    """
    from plnet_plugin.baseline.checkpoint import save_weights, stored_config
    from plnet_plugin.baseline.config import TrainConfig
    from plnet_plugin.baseline.interruption import TrainingInterrupted
    from plnet_plugin.baseline.trainer import Trainer

    out = Path(config.out)
    weights, done, last = out / "model.pt", out / "done.json", out / "checkpoints" / "last.pt"
    identity = run_identity(config)
    wanted = _computed(identity)
    stored = _computed(stored_config(json.loads(done.read_text()))) if done.is_file() else None
    if stored == wanted and weights.is_file():
        print(f"{out}: finished run of the same config, reused", file=sys.stderr)
        return weights
    started = (_computed(run_identity(TrainConfig.from_file(out / "config.yaml")))
               if (out / "config.yaml").is_file() else None)
    resume = last if started == wanted and last.is_file() else None
    if resume is not None:
        print(f"{out}: resuming the interrupted run of the same config", file=sys.stderr)
    elif stored is not None or started is not None:
        differ = sorted(k for k in wanted if (stored or started).get(k) != wanted[k])
        print(f"{out}: the run there has other settings ({', '.join(differ)}); training afresh", file=sys.stderr)
    done.unlink(missing_ok=True)
    try:
        Trainer(config, resume=resume, overwrite=resume is None).train()
    except TrainingInterrupted as exc:
        raise TrainingInterrupted(exc.signum, f"interrupted at step {exc.step}; checkpoint saved; the same command "
                                  f"continues the run in {out}", exc.step) from None
    save_weights(last, weights)
    shutil.rmtree(out / "checkpoints")
    done.write_text(json.dumps(identity, indent=1) + "\n")
    return weights


def test_dataset(data: Path, budget):
    """The held-out synthetic test split at the budget's resolution (frames=1), ordered by frame
    number and then room, so that the first images (the figures, ``test_images``) span the rooms."""
    from torch.utils.data import Subset

    from plnet_plugin.data.sequence import SyntheticIndoor

    dataset = SyntheticIndoor(data, "test", height=budget.height, width=budget.width, frames=1)
    order = sorted(range(len(dataset)), key=lambda i: dataset.target(i)[::-1])
    return Subset(dataset, order)


def evaluate_checkpoint(checkpoint: Path, data: Path, budget, progress: bool = True, examples: int = 0,
                        prior_cache: Path | None = None, max_images: int | None = None) -> dict:
    """``evaluate_model`` of a checkpoint on the first ``max_images`` (None: all) test images under
    the ``synthetic`` protocol."""
    from plnet_plugin.baseline.checkpoint import load_depth_model
    from plnet_plugin.baseline.runtime import resolve_device
    from plnet_plugin.evaluation.loop import evaluate_model

    device = resolve_device(budget.device)
    model, _ = load_depth_model(checkpoint, map_location=device)
    return evaluate_model(model, test_dataset(data, budget), device=device, protocol="synthetic",
                          max_images=max_images, progress=progress, examples=examples,
                          prior_cache=prior_cache)


class ConstantDepth(torch.nn.Module):
    """The untrained reference: the same depth at every pixel (median scaling makes its value moot).

    Its points X = c p all lie on the plane Z = c, so it scores perfect flatness (and straightness up
    to the width of the line rasters) with no depth at all: a trained row must beat its ``rel``
    before its structure numbers mean anything.
    """

    def __init__(self, height: int, width: int):
        super().__init__()
        self.height, self.width = int(height), int(width)

    def forward(self, image: torch.Tensor, K: torch.Tensor) -> dict[int, dict[str, torch.Tensor]]:
        ones = image.new_ones(image.shape[0], 1, *image.shape[-2:])
        return {0: {"depth": ones, "disp": ones}}


def evaluate_reference(data: Path, budget, progress: bool = True, prior_cache: Path | None = None,
                       max_images: int | None = None) -> dict:
    """``evaluate_model`` of :class:`ConstantDepth` on the test split (what :func:`evaluate_checkpoint`
    gives a trained run)."""
    from plnet_plugin.baseline.runtime import resolve_device
    from plnet_plugin.evaluation.loop import evaluate_model

    return evaluate_model(ConstantDepth(budget.height, budget.width), test_dataset(data, budget),
                          device=resolve_device(budget.device), protocol="synthetic", max_images=max_images,
                          progress=progress, prior_cache=prior_cache)
