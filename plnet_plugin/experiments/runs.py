"""One experiment run: its data, its training config, the run cache, and its evaluation.

A finished run's folder holds ``model.pt`` (the depth network's weights and config, no optimiser
state) and ``done.json``, the config it was trained with (less :data:`DISPLAY_FIELDS`), written
atomically; an unreadable ``done.json`` is written again from ``model.pt``'s config.
:func:`train_run` keeps a finished run whose ``done.json`` equals the config asked for (``epochs``
aside when ``max_steps`` sets the run's length, its folders compared as real paths), resumes an interrupted one of the same config and trains anything else afresh, so an interrupted
experiment continues where it stopped and several processes can share one ``--work`` folder
(each with other ``--rows`` or ``--seeds``), the last one evaluating everything; they render the
data one at a time (:func:`prepare_data` holds :func:`folder_lock`).

The budget arguments are an :class:`~plnet_plugin.experiments.budget.AblationBudget` or a
:class:`~plnet_plugin.experiments.budget.DemoBudget`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import platform
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch

#: TrainConfig fields that do not change what a run computes (ignored when reusing a finished run)
DISPLAY_FIELDS = ("progress", "log_every", "tensorboard", "save_every")


def recorded_command(command: str, **folders: Path) -> str:
    """``command`` with each folder's path replaced by its placeholder name (``WORK=Path(...)``), the
    longest path first, so that a results file does not record the machine it ran on."""
    for name, folder in sorted(folders.items(), key=lambda item: -len(str(item[1]))):
        command = command.replace(str(folder), name)
    return command


def machine() -> dict[str, str | None]:
    """What a result depends on besides its command: the processor, the vector instructions of
    PyTorch's CPU kernels (``cpu_capability``) and the cap on oneDNN's (``ONEDNN_MAX_CPU_ISA``;
    None: oneDNN takes the widest the CPU has), and the versions of torch, numpy and OpenCV. On the
    CPU the convolutions run through oneDNN, whose AVX-512 and AVX2 kernels round differently; a run
    of hundreds of steps then ends at other weights (other numbers within the seeds' spread), so
    results files record this (docs/training.md, "The same numbers on another machine").

    Example:
        >>> sorted(machine())
        ['cpu_capability', 'cv2', 'numpy', 'onednn_max_cpu_isa', 'processor', 'torch']
    """
    import cv2

    return {"processor": platform.processor() or platform.machine(),
            "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "onednn_max_cpu_isa": os.environ.get("ONEDNN_MAX_CPU_ISA"), "torch": torch.__version__,
            "numpy": np.__version__, "cv2": cv2.__version__}


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``folder`` (``folder/.lock``, created with the folder) for the
    block: processes sharing ``--work`` take turns (``fcntl.flock``, released when the process ends)."""
    import fcntl

    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def prepare_data(root: str | Path, budget, progress: bool = True) -> Path:
    """Render the synthetic train and test splits into ``root`` (kept when already complete). One
    process renders at a time (:func:`folder_lock`); the others then find the data complete."""
    from plnet_plugin.data.synthetic.writer import write_synthetic_dataset

    root = Path(root)
    with folder_lock(root):
        for split, scenes, frames in (("train", budget.train_scenes, budget.train_frames),
                                      ("test", budget.test_scenes, budget.test_frames)):
            write_synthetic_dataset(root, split, scenes=scenes, frames=frames, height=budget.height,
                                    width=budget.width, seed=budget.data_seed, camera=budget.camera, progress=progress)
    return root


def train_config(overrides: dict, seed: int, budget, data: Path, out: Path, progress: bool = True,
                 method: str = "plnet", prior_warmup: int = 0, plugins: tuple[str, ...] = ()):
    """The resolved TrainConfig of one run: ``method``'s preset, the budget, then ``overrides``;
    then, from the budget, ``planar_param``, ``planar_bounds`` and ``planar_init_depth`` when the
    head is the planar head (the last two only for a head of coefficients), ``disparity_range`` as the depth range of the sigmoid disparity head
    or of the bounded planar head (a ``"disparity"`` planar head is always bounded), and ``prior_warmup``, ``hold_depth_contrast`` and ``keep_depth_spread`` when the run has L_pc or L_lc, ``line_sides`` when it has L_lc. ``plugins`` are registered
    in the run."""
    from plnet_plugin.baseline.config import TrainConfig
    from plnet_plugin.experiments.budget import training_values

    values = {**training_values(budget), "method": method, "data": str(Path(data).resolve()),
              "out": str(Path(out).resolve()), "seed": seed,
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
    consistency = bool(config.w_pc or config.w_lc)
    return dataclasses.replace(config, prior_warmup=prior_warmup if consistency else 0,
                               hold_depth_contrast=consistency and getattr(budget, "hold_depth_contrast", False),
                               keep_depth_spread=consistency and getattr(budget, "keep_depth_spread", False),
                               line_sides=getattr(budget, "line_sides", "both") if config.w_lc else "both").resolve()


def run_identity(config) -> dict:
    """What identifies a run in the cache: its config less :data:`DISPLAY_FIELDS`."""
    return {k: v for k, v in config.to_dict().items() if k not in DISPLAY_FIELDS}


def _computed(identity: dict) -> dict:
    """The part of a run identity that changes what is trained: ``epochs`` only where no
    ``max_steps`` sets the length of the run; paths as real paths
    (:func:`~plnet_plugin.baseline.checkpoint.comparable`); not ``out``, the run folder being
    looked at."""
    from plnet_plugin.baseline.checkpoint import comparable

    return {k: comparable(k, v) for k, v in identity.items()
            if k != "out" and (k != "epochs" or identity.get("max_steps") is None)}


def train_run(config, keep_pose: bool = False) -> Path:
    """Train one config, or keep a finished run of the same config; returns its weights file.

    A finished run keeps ``model.pt`` (:func:`~plnet_plugin.baseline.checkpoint.save_weights`:
    the depth network and the config), with ``keep_pose`` also ``pose.pt`` (the pose network, for
    ``--init-pose``), and ``done.json``; its training checkpoints are deleted. A
    run folder whose ``done.json`` records another config is trained afresh, and one interrupted
    while training with this config (``config.yaml`` matches) is resumed from ``last.pt``. Each
    case is said in one line on stderr. One process trains a run folder at a time
    (:func:`folder_lock`): another that asks for the same run waits, then reuses it.
    """
    from plnet_plugin.baseline.checkpoint import load_checkpoint, save_weights, write_text_atomically
    from plnet_plugin.baseline.config import TrainConfig
    from plnet_plugin.baseline.interruption import TrainingInterrupted
    from plnet_plugin.baseline.trainer import Trainer

    out = Path(config.out)
    with folder_lock(out):
        weights, done, last = out / "model.pt", out / "done.json", out / "checkpoints" / "last.pt"
        identity = run_identity(config)
        wanted = _computed(identity)
        stored = _computed(finished_identity(out)) if done.is_file() else None
        if stored == wanted and weights.is_file():
            if keep_pose and not (out / "pose.pt").is_file():
                raise FileNotFoundError(f"{out}: the finished run there kept no pose.pt; delete the folder to train it "
                                        "again with its pose network kept")
            print(f"{out}: finished run of the same config, reused", file=sys.stderr)
            return weights
        started = (_computed(run_identity(TrainConfig.from_file(out / "config.yaml")))
                   if (out / "config.yaml").is_file() else None)
        resume = last if started == wanted and last.is_file() else None
        if resume is not None:
            print(f"{out}: resuming the interrupted run of the same config", file=sys.stderr)
        elif stored is not None or started is not None:
            there = stored or started
            differ = sorted(k for k in set(wanted) | set(there) if there.get(k, "absent") != wanted.get(k, "absent"))
            print(f"{out}: the run there has other settings ({', '.join(differ)}); training afresh", file=sys.stderr)
        done.unlink(missing_ok=True)
        try:
            Trainer(config, resume=resume, overwrite=resume is None).train()
        except TrainingInterrupted as exc:
            raise TrainingInterrupted(exc.signum, f"interrupted at step {exc.step}; checkpoint saved; the same command "
                                      f"continues the run in {out}", exc.step) from None
        trained = load_checkpoint(last, required=("config", "model"))
        save_weights(trained, weights)
        if keep_pose:
            save_weights(trained, out / "pose.pt", part="pose")
        shutil.rmtree(out / "checkpoints")
        write_text_atomically(done, json.dumps(identity, indent=1) + "\n")
        return weights


def finished_identity(out: Path) -> dict:
    """The run identity of the finished run in ``out``: its ``done.json`` (:func:`read_done`), or,
    when that file cannot be read, the config stored in its ``model.pt``, from which ``done.json``
    is written again (said in one line on stderr).

    Raises:
        ValueError: neither file can be read (naming ``done.json`` and what is wrong with it).
    """
    from plnet_plugin.baseline.checkpoint import CheckpointError, load_checkpoint, write_text_atomically
    from plnet_plugin.baseline.config import TrainConfig

    done = out / "done.json"
    try:
        return read_done(done)
    except ValueError as exc:
        try:
            config = load_checkpoint(out / "model.pt", required=("config",))["config"]
            identity = run_identity(TrainConfig.from_dict(config))
        except (CheckpointError, TypeError, ValueError):
            raise exc from None
    write_text_atomically(done, json.dumps(identity, indent=1) + "\n")
    print(f"{done} could not be read; written again from the config in {out / 'model.pt'}", file=sys.stderr)
    return read_done(done)


def read_done(path: Path) -> dict:
    """The run identity a finished run's ``done.json`` records, with the fields it lacks filled in
    (:func:`~plnet_plugin.baseline.checkpoint.stored_config`).

    Raises:
        ValueError: the file is empty, not JSON, not an object, or holds keys or values that are
            not those of a training config; the message names the file and what is wrong, and
            nothing is deleted.
    """
    from plnet_plugin.baseline.checkpoint import stored_config
    from plnet_plugin.baseline.config import TrainConfig

    advice = f"fix it, or delete {path.parent} to train that run afresh"
    try:
        values = json.loads(path.read_text())
    except (ValueError, OSError) as exc:
        raise ValueError(f"{path} is not readable JSON ({' '.join(str(exc).split())}); {advice}") from None
    if not isinstance(values, dict):
        raise ValueError(f"{path} must hold a JSON object, got {type(values).__name__}; {advice}")
    try:
        TrainConfig.from_dict({k: v for k, v in values.items() if k not in DISPLAY_FIELDS})
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}; {advice}") from None
    return stored_config(values)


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
