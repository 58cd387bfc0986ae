"""The run folder of a training run: what is in it, refusing to replace it, clearing it, pruning it.

A run folder holds ``config.yaml``, ``metrics.jsonl``, ``checkpoints/`` (``last.pt``,
``step_<N>.pt``) and, with ``--tensorboard``, ``tensorboard/``. A new run never replaces an
existing one unless asked: it continues it (``--resume``) or clears those files first
(``--overwrite``); other files in the folder are left alone.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from plnet_plugin.baseline.checkpoint import CheckpointError

#: what a training run writes into its folder (and ``--overwrite`` deletes)
RUN_FILES = ("config.yaml", "metrics.jsonl", "checkpoints", "tensorboard")


class RunExistsError(ValueError):
    """The run folder already holds a run and neither resuming nor overwriting was asked for."""


def last_logged_step(out: Path) -> int | None:
    """The step of the last line of ``metrics.jsonl``, or None."""
    try:
        lines = (out / "metrics.jsonl").read_text().splitlines()
        return int(json.loads(lines[-1])["step"]) if lines else None
    except (OSError, ValueError, KeyError, TypeError):
        return None


def check_run_folder(out: Path, resume: Path | None, overwrite: bool) -> None:
    """Check ``out`` before anything is built or written.

    Raises:
        ValueError: ``out`` is a file, or both ``resume`` and ``overwrite`` are given.
        CheckpointError: the checkpoint to resume from does not exist.
        RunExistsError: ``out`` holds a run and neither ``resume`` nor ``overwrite`` is given.
    """
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} is a file, expected a run folder")
    if resume is not None and overwrite:
        raise ValueError("--resume continues the run in --out and --overwrite deletes it: give one of them")
    if resume is not None:
        if resume.is_dir():
            raise CheckpointError(f"--resume {str(resume)!r} is a folder, expected a checkpoint file")
        if not resume.is_file():
            raise CheckpointError(f"checkpoint {str(resume)!r} to resume from not found")
        return
    present = [name for name in RUN_FILES if (out / name).exists()]
    if present and not overwrite:
        step = last_logged_step(out)
        where = f" (last logged step {step})" if step is not None else ""
        raise RunExistsError(
            f"--out {str(out)!r} already holds a run{where}: {', '.join(present)}; continue it with --resume, "
            f"or start afresh with --overwrite (deletes {', '.join(present)})"
        )


def clear_run_folder(out: Path) -> None:
    """Delete the files of a previous run in ``out`` (:data:`RUN_FILES`)."""
    for name in RUN_FILES:
        path = out / name
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)


def prune_step_checkpoints(ckpt_dir: Path, keep: int | None) -> list[Path]:
    """Delete all but the newest ``keep`` ``step_<N>.pt`` files (None: keep all); returns the deleted."""
    if keep is None:
        return []
    steps = sorted(ckpt_dir.glob("step_*.pt"))
    stale = steps[: max(0, len(steps) - keep)]
    for path in stale:
        path.unlink()
    return stale


def remove_stale_temporaries(ckpt_dir: Path) -> None:
    """Delete temporary checkpoint files a killed run left behind (``last.pt`` is never partial)."""
    if ckpt_dir.is_dir():
        for tmp in ckpt_dir.glob(".*.tmp"):
            tmp.unlink(missing_ok=True)
