"""Training checkpoints: atomic writes, ``weights_only`` loading, RNG states as tensors.

A checkpoint is a dict (see ``docs/architecture.md``): ``step``, ``epoch``, ``config`` (plain
dict of the resolved ``TrainConfig``), ``model`` (state dict of the ``SfMModel``: ``depth.*`` and
``pose.*``), ``optimizer``, ``scheduler``, ``scaler``, ``rng`` (tensors), ``sampler`` (epoch and
position in the epoch), ``plugins`` (names), ``nonfinite`` (skipped-step counter). It contains only
tensors and plain Python values, so ``torch.load(path, weights_only=True)`` opens it without
running code.

Example:
    >>> import tempfile, os
    >>> path = os.path.join(tempfile.mkdtemp(), "c.pt")
    >>> _ = save_checkpoint({"step": 3, "rng": rng_state()}, path)
    >>> load_checkpoint(path)["step"]
    3
"""

from __future__ import annotations

import os
import random
import re
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import torch

#: keys every training checkpoint must have
REQUIRED_KEYS = ("step", "epoch", "config", "model", "optimizer", "scheduler", "rng", "sampler")


#: config fields that change the network or the meaning of its weights; a resume must match them
ARCHITECTURE_FIELDS = ("num_layers", "scales", "head", "height", "width", "frames", "modulation", "min_depth", "max_depth",
                       "planar_bounds", "planar_param", "pose", "pose_translation_scale")

#: fields a stored config may lack, with the value that rebuilds the run that stored it: a run
#: whose config has no ``planar_bounds``, ``planar_init_depth`` or ``planar_param`` trained an
#: unbounded planar head of coefficients from PyTorch's random initialisation, one without
#: ``init_pose`` took no pose weights of their own, one without ``motion_from`` warped with
#: its own motion, and one without ``line_sides`` drew L_lc's sets across both sides of a line
STORED_DEFAULTS = {"planar_bounds": False, "planar_init_depth": None, "planar_param": "coefficients",
                   "init_pose": None, "motion_from": None, "hold_depth_contrast": False,
                   "keep_depth_spread": False, "spread_reference": "own", "line_sides": "both"}


def stored_config(values: dict[str, Any]) -> dict[str, Any]:
    """A resolved config read back from a run (a checkpoint's or ``done.json``), with the fields of
    :data:`STORED_DEFAULTS` that it lacks filled in."""
    return {**values, **{k: v for k, v in STORED_DEFAULTS.items() if k not in values}}


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, or does not fit the model/config it is loaded into."""


def rng_state(generators: dict[str, torch.Generator] | None = None) -> dict[str, torch.Tensor]:
    """The torch, numpy and python RNG states, that of the current CUDA device (once CUDA is in
    use), and those of ``generators``, as tensors."""
    np_state = np.random.get_state()
    py_version, py_internal, py_gauss = random.getstate()
    state = {
        "torch": torch.get_rng_state(),
        "numpy_keys": torch.from_numpy(np.asarray(np_state[1], dtype=np.int64)),
        "numpy_pos": torch.tensor([np_state[2], np_state[3]], dtype=torch.int64),
        "numpy_gauss": torch.tensor([np_state[4]], dtype=torch.float64),
        "python": torch.tensor(py_internal, dtype=torch.int64),
        "python_version": torch.tensor(py_version, dtype=torch.int64),
        "python_gauss": torch.tensor([float("nan") if py_gauss is None else py_gauss], dtype=torch.float64),
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state()[None]  # the device this process trains on, as a (1, L) row
    for name, gen in (generators or {}).items():
        state[f"generator/{name}"] = gen.get_state()
    return state


def cuda_rng_row(rows: torch.Tensor, device: int) -> torch.Tensor:
    """The stored CUDA RNG state to restore on CUDA device ``device``: the one row
    :func:`rng_state` stores (the writer's own device), or, of a checkpoint that stored one row per
    visible device, that device's row (the first when the writer saw fewer devices)."""
    return rows[0] if len(rows) == 1 or device >= len(rows) else rows[device]


def set_rng_state(state: dict[str, torch.Tensor], generators: dict[str, torch.Generator] | None = None) -> None:
    """Restore what :func:`rng_state` returned (missing generators keep their state)."""
    torch.set_rng_state(state["torch"].cpu())
    keys = state["numpy_keys"].cpu().numpy().astype(np.uint32)
    pos, has_gauss = (int(v) for v in state["numpy_pos"].tolist())
    np.random.set_state(("MT19937", keys, pos, has_gauss, float(state["numpy_gauss"][0])))
    gauss = float(state["python_gauss"][0])
    random.setstate((int(state["python_version"]), tuple(int(v) for v in state["python"].tolist()),
                     None if np.isnan(gauss) else gauss))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state(cuda_rng_row(state["cuda"], torch.cuda.current_device()).cpu())
    for name, gen in (generators or {}).items():
        key = f"generator/{name}"
        if key in state:
            gen.set_state(state[key].cpu())


def write_atomically(path: str | Path, write: Callable[[BinaryIO], None]) -> Path:
    """Call ``write(file)`` on a temporary file in ``path``'s folder, fsync it, then rename it to
    ``path``: a reader (or a process killed at any moment) sees either the previous complete file
    or the new complete file, never a partial one. Parent folders are created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return path


def write_text_atomically(path: str | Path, text: str) -> Path:
    """:func:`write_atomically` of UTF-8 ``text``."""
    return write_atomically(path, lambda fh: fh.write(text.encode()))


def save_checkpoint(payload: dict[str, Any], path: str | Path) -> Path:
    """Write ``payload`` atomically (:func:`write_atomically`): a reader, or a run killed at any
    moment, sees either the previous complete file or the new complete file, never a partial one.
    """
    return write_atomically(path, lambda fh: torch.save(payload, fh))


def load_failure(exc: Exception) -> str:
    """Why ``torch.load(weights_only=True)`` failed, in one line of whole sentences.

    Of torch's message for a file it refuses to unpickle, only the unpickler's own reason is kept:
    the rest advises loading with ``weights_only=False``, which runs code from the file, and a
    plnet_plugin checkpoint never needs it.
    """
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))
    if "WeightsUnpickler error:" in text:
        reason = " ".join(text.split("WeightsUnpickler error:", 1)[1].split("Check the documentation")[0].split())
        first = re.match(r".*?[.!?](?=\s|$)", reason)
        return f"torch.load(weights_only=True) refused it: {first.group(0) if first else reason}"
    if isinstance(exc, EOFError):
        return "the file is empty or truncated"
    text = " ".join(text.split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu", required: tuple[str, ...] = (),
                    mmap: bool = False) -> dict:
    """``torch.load(path, weights_only=True)`` with clear errors.

    Args:
        path: checkpoint file.
        map_location: where tensors go (default CPU).
        required: keys the checkpoint must contain.
        mmap: map the tensors' storage from the file instead of reading it (for the plain values).

    Raises:
        CheckpointError: missing file, unreadable/corrupt file, not a dict, or missing keys.
    """
    path = Path(path)
    if path.is_dir():
        raise CheckpointError(f"checkpoint {str(path)!r} is a folder, expected a file such as RUN/checkpoints/last.pt")
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} not found")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True, mmap=mmap)
    except Exception as exc:
        raise CheckpointError(
            f"checkpoint {str(path)!r} is corrupt or not a plnet_plugin checkpoint ({load_failure(exc)})"
        ) from exc
    if not isinstance(ckpt, dict):
        raise CheckpointError(f"checkpoint {str(path)!r} must hold a dict, got {type(ckpt).__name__}")
    missing = [k for k in required if k not in ckpt]
    if missing:
        raise CheckpointError(f"checkpoint {str(path)!r} lacks {missing}; it is not a plnet_plugin training checkpoint")
    return ckpt


def load_state(module: torch.nn.Module, state: dict[str, torch.Tensor], what: str, path: str | Path) -> None:
    """``module.load_state_dict(state)`` raising :class:`CheckpointError` on mismatching keys/shapes."""
    try:
        module.load_state_dict(state)
    except RuntimeError as exc:
        raise CheckpointError(
            f"checkpoint {str(path)!r}: the stored {what} does not fit this configuration "
            f"(different --method/--head/--num-layers/--scales?): {' '.join(str(exc).split())}"
        ) from exc


#: config fields that name a file or folder: two runs agree on one when both name the same real path
PATH_FIELDS = ("data", "init", "init_pose", "motion_from", "prior_cache_dir", "pretrained")


def comparable(field: str, value: Any) -> Any:
    """A config value as two runs' settings are compared: a :data:`PATH_FIELDS` value as its real
    path (named relatively, absolutely or through a symbolic link, a folder is one folder; a
    relative path resolves against the working directory), any other value as it is."""
    return os.path.realpath(value) if field in PATH_FIELDS and value is not None else value


def config_differences(stored: dict, config, fields) -> dict[str, tuple[Any, Any]]:
    """``{field: (stored value, config's value)}`` of the ``fields`` in which a stored config
    (:func:`stored_config` fills the fields it lacks) and ``config`` differ, paths compared as
    :func:`comparable` says."""
    stored = stored_config(stored)
    return {k: (stored.get(k), getattr(config, k)) for k in fields
            if comparable(k, stored.get(k)) != comparable(k, getattr(config, k))}


def check_compatible(path: str | Path, stored: dict, config, ignore: tuple[str, ...] = ()) -> None:
    """Raise :class:`CheckpointError` when the stored config's :data:`ARCHITECTURE_FIELDS` (but
    ``ignore``) differ from those of ``config``, the run the checkpoint is loaded into."""
    diff = config_differences(stored, config, [k for k in ARCHITECTURE_FIELDS if k not in ignore])
    if diff:
        raise CheckpointError(
            f"checkpoint {str(path)!r} is incompatible with this run: "
            + ", ".join(f"{k}: checkpoint {a!r} vs run {b!r}" for k, (a, b) in diff.items())
        )


def save_weights(checkpoint: str | Path | dict, path: str | Path, part: str = "depth") -> Path:
    """Write one network of a training checkpoint and its config to ``path``, without the other
    network and the optimiser state (a third of the size or less).

    ``checkpoint`` is the file or, to write both parts from one read, what :func:`load_checkpoint`
    returned for it. ``part`` ``"depth"`` (default) keeps the depth network, which
    :func:`load_depth_model` reads; ``"pose"`` keeps the pose network, which ``--init-pose`` reads."""
    if part not in ("depth", "pose"):
        raise ValueError(f"part must be 'depth' or 'pose', not {part!r}")
    ckpt = checkpoint if isinstance(checkpoint, dict) else load_checkpoint(checkpoint, required=("config", "model"))
    weights = {k: v for k, v in ckpt["model"].items() if k.startswith(f"{part}.")}
    return save_checkpoint({"step": ckpt.get("step"), "config": ckpt["config"], "plugins": ckpt.get("plugins", []),
                            "model": weights}, path)


def load_depth_model(path: str | Path, map_location: str | torch.device = "cpu"):
    """The trained depth network of a checkpoint, ready for inference.

    The network is rebuilt from the stored config (heads come from the plugins the run used, found
    through the entry-point group and the stored ``plugins`` list); the pose net is dropped.

    Args:
        path: a checkpoint written by ``plnet train`` (e.g. ``RUN/checkpoints/last.pt``).
        map_location: device of the returned model (default CPU).

    Returns:
        ``(model, config)``: a :class:`~plnet_plugin.baseline.model.DepthModel` in eval mode
        (``model(image, K)`` -> ``{scale: {"disp", "depth", ...}}``, ``model.height``,
        ``model.width``) and the run's resolved ``TrainConfig``.

    Raises:
        CheckpointError: missing/corrupt file, or weights that do not fit the stored config.
    """
    from plnet_plugin.baseline.config import TrainConfig
    from plnet_plugin.baseline.model import build_depth_model
    from plnet_plugin.baseline.plugins import make_plugin_manager

    ckpt = load_checkpoint(path, map_location, required=("config", "model"))
    try:
        config = TrainConfig.from_dict(stored_config(ckpt["config"])).resolve()
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint {str(path)!r} has an invalid config: {exc}") from exc
    pm = make_plugin_manager(config.plugins, config.entry_points)
    model = build_depth_model(config, pm, pretrained=False)
    prefix = "depth."
    state = {k[len(prefix):]: v for k, v in ckpt["model"].items() if k.startswith(prefix)}
    load_state(model, state, "depth network", path)
    return model.to(map_location).eval(), config
