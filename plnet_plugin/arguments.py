"""Argument types of the command lines: they check a value while the command line is parsed,
before a sub-command creates anything. Each raises ``argparse.ArgumentTypeError``, which the parser
reports as ``plnet <command>: error: argument --flag: <message>``."""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def int_at_least(low: int):
    """An argparse ``type``: an integer >= ``low``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    return parse


def float_at_least(low: float, exclusive: bool = False):
    """An argparse ``type``: a finite number >= ``low`` (> ``low`` when ``exclusive``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not math.isfinite(value) or value < low or (exclusive and value == low):
            raise argparse.ArgumentTypeError(f"must be {'>' if exclusive else '>='} {low:g}, got {text}")
        return value

    return parse


#: an argparse ``type``: a finite number > 0
positive_float = float_at_least(0.0, exclusive=True)


def existing(kind: str | None = None):
    """An argparse ``type``: a path that exists (and is a ``"file"`` or a ``"folder"`` when given)."""

    def parse(text: str) -> Path:
        path = Path(text)
        if not path.exists():
            raise argparse.ArgumentTypeError(f"{text!r} does not exist")
        if kind == "file" and not path.is_file():
            raise argparse.ArgumentTypeError(f"{text!r} is a folder, expected a file")
        if kind == "folder" and not path.is_dir():
            raise argparse.ArgumentTypeError(f"{text!r} is a file, expected a folder")
        return path

    return parse


#: argparse ``type``s: an existing file, an existing folder
existing_file, existing_dir = existing("file"), existing("folder")


def output_dir(text: str) -> Path:
    """An argparse ``type``: a folder to write into (it may not exist yet; it must not be a file)."""
    path = Path(text)
    for part in (path, *path.parents):
        if part.exists():
            if not part.is_dir():
                raise argparse.ArgumentTypeError(f"{str(part)!r} is a file, expected a folder")
            break
    return path


def output_file(text: str) -> Path:
    """An argparse ``type``: a file to write (it must not be a folder; its folder must not be a file)."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, expected a file name")
    output_dir(str(path.parent))
    return path


def device(text: str) -> str:
    """An argparse ``type``: ``auto``, or ``cpu``, ``cuda`` or ``cuda:N`` of a device this machine
    has (returned as given; :func:`plnet_plugin.baseline.runtime.resolve_device` resolves ``auto``)."""
    import torch

    if text == "auto":
        return text

    try:
        parsed = torch.device(text)
    except RuntimeError:
        raise argparse.ArgumentTypeError(f"expected auto, cpu, cuda or cuda:N, got {text!r}") from None
    if parsed.type == "cuda":
        if not torch.cuda.is_available():
            raise argparse.ArgumentTypeError(f"{text!r} requested but CUDA is not available")
        if parsed.index is not None and parsed.index >= torch.cuda.device_count():
            raise argparse.ArgumentTypeError(f"{text!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    elif parsed.type != "cpu":
        raise argparse.ArgumentTypeError(f"expected auto, cpu, cuda or cuda:N, got {text!r}")
    return text
