"""Where a training run logs its scalars: ``metrics.jsonl`` and, optionally, TensorBoard events.

Only rank 0 logs; on the other ranks :class:`RunLog` is inert.
"""

from __future__ import annotations

import json
from pathlib import Path


class RunLog:
    """``<out>/metrics.jsonl`` (one JSON object per logged step, appended) and TensorBoard events
    under ``<out>/tensorboard`` when ``tensorboard`` is set.

    Args:
        out: the run folder (must exist).
        tensorboard: also write TensorBoard events (needs the ``tensorboard`` extra).
        enabled: False on the ranks other than 0: nothing is opened or written.
    """

    def __init__(self, out: str | Path, tensorboard: bool = False, enabled: bool = True):
        self.metrics = self.writer = None
        if not enabled:
            return
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(Path(out) / "tensorboard")
        self.metrics = open(Path(out) / "metrics.jsonl", "a")

    def write(self, step: int, scalars: dict[str, float]) -> None:
        """Log the scalars of ``step`` (flushed at once)."""
        if self.metrics is not None:
            self.metrics.write(json.dumps({"step": step, **scalars}) + "\n")
            self.metrics.flush()
        if self.writer is not None:
            for name, value in scalars.items():
                self.writer.add_scalar(name, value, step)

    def close(self) -> None:
        if self.metrics is not None:
            self.metrics.close()
        if self.writer is not None:
            self.writer.close()
