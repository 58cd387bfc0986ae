"""Resuming a run continues the run that is there.

The settings of a resumed run are those stored with its checkpoint (the same as ``RUN/config.yaml``);
only the fields of :data:`RESUMABLE_FIELDS`, which change nothing a step computes (the step budget,
the logging and saving intervals, the progress bar, the workers, the device, the run folder, the
checkpoints kept), may be given other values. Any other setting given with a different value is
refused before anything is built, in one line naming each field and both values; a run with other
settings starts from the checkpoint's weights with ``--init`` in a new ``--out``.

Example:
    >>> resumable_flags().split(", ")[:3]
    ['--steps', '--epochs', '--log-every']
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from plnet_plugin.baseline.checkpoint import (
    CheckpointError,
    config_differences,
    load_checkpoint,
    stored_config,
    write_text_atomically,
)

#: settings a resume may change: none of them changes what a step computes (``num_workers``: the
#: data order and augmentation are seeded per sample; ``device``: up to the device's rounding)
RESUMABLE_FIELDS = ("max_steps", "epochs", "log_every", "save_every", "progress", "num_workers", "device",
                    "keep_checkpoints", "max_nonfinite", "tensorboard", "out")


def resumable_flags() -> str:
    """The flags of :data:`RESUMABLE_FIELDS`, as ``plnet train`` spells them."""
    return ", ".join("--steps" if name == "max_steps" else "--" + name.replace("_", "-") for name in RESUMABLE_FIELDS)


def checkpoint_path(out: str | Path, resume: str | Path) -> Path:
    """The checkpoint ``--resume`` names: ``"last"`` is ``<out>/checkpoints/last.pt``."""
    return Path(out) / "checkpoints" / "last.pt" if str(resume) == "last" else Path(resume)


def read_stored_config(path: str | Path) -> dict[str, Any]:
    """The resolved config stored in a training checkpoint (memory-mapped: its tensors are not read).

    Raises:
        CheckpointError: missing or corrupt file, or one without a config.
    """
    ckpt = load_checkpoint(path, required=("config",), mmap=True)
    if not isinstance(ckpt["config"], dict):
        raise CheckpointError(f"checkpoint {str(path)!r} has an invalid config: {type(ckpt['config']).__name__}")
    return stored_config(ckpt["config"])


def resume_config(given: dict[str, Any], resume: str | Path):
    """The resolved ``TrainConfig`` of ``plnet train --resume``: the checkpoint's stored settings
    with the ``given`` ones (config file and flags) on top, checked by :func:`check_resume`.

    Raises:
        CheckpointError: the checkpoint is missing or corrupt, or a given setting outside
            :data:`RESUMABLE_FIELDS` differs from the stored one.
    """
    from plnet_plugin.baseline.config import TrainConfig
    from plnet_plugin.baseline.run_folder import check_run_folder

    out = given.get("out") or str(Path("runs") / given.get("method", "plnet"))
    path = checkpoint_path(out, resume)
    check_run_folder(Path(out), path, overwrite=False)
    stored = read_stored_config(path)
    config = TrainConfig.from_dict({**stored, **given, "out": out}).resolve()
    check_resume(path, stored, config)
    return config


def check_resume(path: str | Path, stored: dict[str, Any], config) -> None:
    """Raise :class:`CheckpointError` when ``config`` differs from the checkpoint's ``stored``
    settings in a field outside :data:`RESUMABLE_FIELDS`, naming each field and both values."""
    from plnet_plugin.baseline.config import TrainConfig

    fields = [name for name in TrainConfig.__dataclass_fields__ if name not in RESUMABLE_FIELDS]
    diff = config_differences(stored, config, fields)
    if diff:
        differences = ", ".join(f"{k}: checkpoint {a!r} vs run {b!r}" for k, (a, b) in diff.items())
        raise CheckpointError(
            f"checkpoint {str(path)!r} is incompatible with this run: --resume continues the run as it was set up, "
            f"and these settings differ from it: {differences}; a resume may change only {resumable_flags()}; to "
            f"train on with other settings, start a new run from its weights: --init {path} --out NEW_FOLDER"
        )


def truncate_metrics(path: Path, step: int) -> int:
    """Drop the lines of ``metrics.jsonl`` logged after ``step`` (the steps a killed run did after
    its checkpoint, which the resumed run does again), and a last line cut short; returns how many
    lines were dropped. The file is rewritten atomically.

    Raises:
        ValueError: a complete line that is not a JSON object with an integer ``step``.
    """
    if not path.is_file():
        return 0
    text = path.read_text()
    lines = text.splitlines()
    if lines and not text.endswith("\n"):
        lines.pop()  # written in part when the run was killed
    kept = []
    for number, line in enumerate(lines, start=1):
        try:
            record = json.loads(line)
            logged = record["step"]
        except (ValueError, TypeError, KeyError):
            raise ValueError(f"{path}: line {number} is not a JSON object with a 'step'; fix or remove that line, "
                             f"then resume again") from None
        if not isinstance(logged, int):
            raise ValueError(f"{path}: line {number} has step {logged!r}, expected an integer")
        if logged <= step:
            kept.append(line)
    dropped = len(text.splitlines()) - len(kept)
    if dropped:
        write_text_atomically(path, "".join(line + "\n" for line in kept))
    return dropped
