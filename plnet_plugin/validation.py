"""Argument checks shared by the public functions.

Every check raises :class:`ValueError` naming the argument, what it got and what was expected, so a
wrong call fails at its entry point instead of deep inside a broadcast.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import torch

_state = threading.local()


def check_tensor(x, name: str, ndim: int, channels: int | None = None, floating: bool = True) -> None:
    """Check that ``x`` is a tensor of rank ``ndim`` (with ``channels`` at dim 1 when given)."""
    if not isinstance(x, torch.Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions, got shape {tuple(x.shape)}")
    if channels is not None and x.shape[1] != channels:
        raise ValueError(f"{name} must have {channels} channels at dim 1, got shape {tuple(x.shape)}")
    if floating and not x.is_floating_point():
        raise ValueError(f"{name} must be a floating-point tensor, got dtype {x.dtype}")


def tracing() -> bool:
    """Whether the code runs under ``torch.export``, ``torch.compile`` or ``torch.jit.trace``.

    Checks that read tensor values (NaN, zero focal length) are skipped there: they would be
    data-dependent branches in the graph.
    """
    return torch.compiler.is_exporting() or torch.compiler.is_compiling() or torch.jit.is_tracing()


@contextmanager
def value_checks(enabled: bool) -> Iterator[None]:
    """Turn the checks that read tensor values on or off in this thread (default on).

    Reading a value (a NaN, a range, a zero focal length) copies it to the host, which waits for
    the accelerator to finish its queued work. The trainer's step runs with them off and checks
    its loss for non-finite values once instead.

    Example:
        >>> with value_checks(False):
        ...     check_finite(torch.tensor([float("nan")]), "x")   # not read, no error
    """
    previous = getattr(_state, "enabled", True)
    _state.enabled = enabled
    try:
        yield
    finally:
        _state.enabled = previous


def skip_value_checks() -> bool:
    """Whether checks that read tensor values are skipped: while tracing (:func:`tracing`) or
    inside ``value_checks(False)``."""
    return not getattr(_state, "enabled", True) or tracing()


def check_finite(x: torch.Tensor, name: str) -> None:
    """Check that ``x`` holds no NaN or infinity (see :func:`skip_value_checks`)."""
    if skip_value_checks():
        return
    if not torch.isfinite(x).all():
        raise ValueError(f"{name} contains NaN or infinite values")


def check_labels(labels, name: str = "labels") -> None:
    """Check an integer label map batch of shape (B, H, W)."""
    if not isinstance(labels, torch.Tensor):
        hint = ": convert with torch.from_numpy" if isinstance(labels, np.ndarray) else ""
        raise ValueError(f"{name} must be a torch.Tensor, got {type(labels).__name__}{hint}")
    if labels.ndim == 2:
        raise ValueError(
            f"{name} must have shape (B, H, W), got one image's map of shape {tuple(labels.shape)}: "
            f"add the batch dimension, {name}[None], or stack the maps of a batch with torch.stack"
        )
    if labels.ndim != 3:
        raise ValueError(f"{name} must have shape (B, H, W), got shape {tuple(labels.shape)}")
    if labels.is_floating_point() or labels.is_complex() or labels.dtype == torch.bool:
        raise ValueError(f"{name} must be an integer tensor of instance ids, got dtype {labels.dtype}")


def as_label_batch(labels, batch: int, device: torch.device, name: str = "labels") -> torch.Tensor:
    """Label maps as an integer (B, H, W) tensor on ``device``.

    Also accepts numpy arrays (what the extractors return) and, for a batch of one image, a single
    (H, W) map; an (H, W) map for a larger batch raises ``ValueError`` naming the fix.
    """
    if isinstance(labels, np.ndarray):
        labels = torch.from_numpy(labels).to(device)
    if isinstance(labels, torch.Tensor) and labels.ndim == 2 and batch == 1:
        labels = labels.unsqueeze(0)
    check_labels(labels, name)
    return labels


#: values this far outside [0, 1] still round into 0..255 (half a grey level)
RANGE_TOLERANCE = 0.5 / 255


def check_unit_range(image: torch.Tensor, name: str) -> None:
    """Check that ``image`` holds colours in [0, 1] (see :func:`skip_value_checks`).

    A normalised image, e.g. (x - 0.45) / 0.225, gives other priors and another L_cos edge weight
    without any error, so it is refused with the range it had.
    """
    if skip_value_checks() or image.numel() == 0:
        return
    low, high = float(image.min()), float(image.max())
    if low < -RANGE_TOLERANCE or high > 1 + RANGE_TOLERANCE:
        raise ValueError(
            f"{name} must hold colours in [0, 1], got values in [{low:.3g}, {high:.3g}]; un-normalise a "
            "normalised image first (x * std + mean)"
        )


def check_same_grid(
    a: torch.Tensor, name_a: str, b: torch.Tensor, name_b: str, broadcast_batch: bool = False
) -> None:
    """Check that two tensors share batch size and the trailing (H, W).

    With ``broadcast_batch``, ``b`` may also have batch size 1 (e.g. rays shared by a batch).
    """
    batch_ok = a.shape[0] == b.shape[0] or (broadcast_batch and b.shape[0] == 1)
    if not batch_ok or a.shape[-2:] != b.shape[-2:]:
        extra = " (or batch size 1)" if broadcast_batch else ""
        raise ValueError(
            f"{name_a} {tuple(a.shape)} and {name_b} {tuple(b.shape)} must share batch size{extra} and (H, W)"
        )


def check_intrinsics(K, name: str = "K") -> torch.Tensor:
    """Check intrinsics of shape (B, 3, 3) or (3, 3); return them as (B, 3, 3)."""
    if not isinstance(K, torch.Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(K).__name__}")
    if K.ndim == 2:
        K = K.unsqueeze(0)
    if K.ndim != 3 or K.shape[-2:] != (3, 3):
        raise ValueError(f"{name} must have shape (B, 3, 3) or (3, 3), got shape {tuple(K.shape)}")
    if not K.is_floating_point():
        raise ValueError(f"{name} must be a floating-point tensor, got dtype {K.dtype}")
    return K


def read_numbers(path, what: str) -> np.ndarray:
    """The whitespace-separated numbers of a text file, float64 (1-D).

    Raises:
        ValueError: a token is not a number, or the file is not text; the message names ``what``
            and the file.
    """
    try:
        tokens = open(path, encoding="utf-8").read().split()
    except UnicodeDecodeError:
        raise ValueError(f"{what} {path} is not a text file") from None
    try:
        return np.array(tokens, dtype=np.float64)
    except ValueError:
        bad = next(t for t in tokens if not is_number(t))
        raise ValueError(f"{what} {path}: expected numbers, got {bad!r}") from None


def is_number(token: str) -> bool:
    """Whether ``float(token)`` reads the string."""
    try:
        float(token)
    except ValueError:
        return False
    return True
