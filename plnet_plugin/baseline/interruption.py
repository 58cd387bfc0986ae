"""Stopping a training run without losing its steps: SIGINT / SIGTERM, and a batch that cannot be read.

While :meth:`Trainer.train <plnet_plugin.baseline.trainer.Trainer.train>` runs, :class:`StopSignals`
turns the first SIGINT (Ctrl-C) or SIGTERM (what schedulers send before they pre-empt a job) into
a request: the step in progress finishes, ``last.pt`` is written at that step, and the trainer
raises :class:`TrainingInterrupted` (``plnet train`` exits 130 or 143). Further signals are
ignored meanwhile (SIGKILL stops at once; ``last.pt`` stays the last complete one). A batch that
fails to load raises :class:`DataError` after the same save. Under DDP the ranks agree on both
before each step (:func:`agree_to_stop`), so all of them stop at the same step, rank 0 writes,
and every rank exits.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator

import torch

from plnet_plugin.baseline.runtime import all_ranks_reduce

#: the signals that stop a run cleanly
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class TrainingInterrupted(KeyboardInterrupt):
    """A stop signal ended the run after saving its work. A ``KeyboardInterrupt``, so that code
    catching ``Exception`` lets it through, as it does Ctrl-C.

    Attributes:
        signum: the signal number (2 SIGINT, 15 SIGTERM); ``exit_status`` is 128 + signum.
        step: the last completed step, which ``last.pt`` holds (None: several runs stopped).
    """

    def __init__(self, signum: int, message: str, step: int | None = None):
        self.signum, self.step = signum, step
        self.exit_status = 128 + signum
        super().__init__(message)


class DataError(ValueError):
    """A training batch could not be read (the message names the file); ``last.pt`` was saved first."""


class StopSignals:
    """Context manager recording the first SIGINT / SIGTERM in :attr:`received` (0: none); later
    ones are ignored until the context ends (a scheduler or a launcher may send one twice).

    Handlers are installed only in the main thread (elsewhere the context is inert); the previous
    ones come back on exit.
    """

    def __init__(self):
        self.received = 0
        self._previous: dict[int, object] = {}

    def _handle(self, signum, frame) -> None:
        self.received = self.received or signum

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._handle) for s in STOP_SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}


def agree_to_stop(signum: int, failed: bool, world_size: int, device: torch.device) -> tuple[int, bool]:
    """``(signal, data error)`` as every rank sees it: the largest signal number and whether any
    rank failed to load its batch (unchanged in a one-process run)."""
    if world_size == 1:
        return signum, failed
    flags = all_ranks_reduce(torch.tensor([signum, int(failed)], device=device), world_size, "max")
    return int(flags[0]), bool(flags[1])


def next_batch(batches: Iterator) -> tuple[dict | None, Exception | None]:
    """``(batch, None)``, ``(None, None)`` at the end of the epoch, or ``(None, error)`` when the
    batch cannot be loaded (an unreadable file, a reader's error)."""
    try:
        return next(batches), None
    except StopIteration:
        return None, None
    except Exception as exc:
        return None, exc


def stop_error(step: int, signum: int, failure: Exception | None) -> Exception:
    """What a run stopped after ``step`` (saved) raises: :class:`TrainingInterrupted` for a signal,
    else :class:`DataError` naming the failure (None: it happened on another rank)."""
    if signum:
        return TrainingInterrupted(signum, f"interrupted at step {step}; checkpoint saved; continue with --resume", step)
    from plnet_plugin.errors import error_line

    reason = error_line(failure) if failure is not None else "another process could not load its batch"
    error = DataError(f"could not load the batch of step {step + 1}: {reason}; checkpoint saved at step {step}; "
                      "fix or remove the file, then continue with --resume")
    error.__cause__ = failure
    return error
