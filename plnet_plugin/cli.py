"""The ``plnet`` command line: one entry point, one sub-command per module, one error path.

Each sub-command lives in the module that owns the work and exposes two functions,
``add_arguments(parser)`` and ``main(args) -> int``; ``args.command_line`` holds the command as
typed (``plnet ablate ...``), for a sub-command that records it with its results. Modules are
imported only when their sub-command runs, so ``plnet --help`` stays fast and a missing optional
extra only affects the command that needs it.

Errors: a bad argument, a missing or unreadable file, a corrupt checkpoint or image, and any
``ValueError`` / ``OSError`` a sub-command raises become one line on stderr,
``plnet <command>: error: <message>``, and exit status 2, with no traceback; ``PLNET_DEBUG=1`` in
the environment lets the exception through with its traceback. Ctrl-C prints
``plnet <command>: interrupted`` and exits 130 (a training run first saves its last step and says
so, exit 130 or 143 after SIGTERM); warnings print as ``plnet <command>: warning: ...``. The argument types below (:func:`int_at_least`,
:func:`output_dir`, ...) check values while the command line is parsed, before a sub-command
creates anything.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import shlex
import sys
import warnings
from pathlib import Path

#: sub-command name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("plnet_plugin.experiments.demo_cli", "generate data, train baseline and PLNet briefly, compare them"),
    "synth": ("plnet_plugin.data.synth_cli", "render the embedded synthetic indoor video dataset"),
    "priors": ("plnet_plugin.priors.cache", "cache superpixel and line label maps for a folder of images"),
    "train": ("plnet_plugin.baseline.cli", "train the bundled baseline or PLNet"),
    "eval": ("plnet_plugin.evaluation.evaluate", "evaluate a checkpoint: depth, flatness, straightness"),
    "predict": ("plnet_plugin.evaluation.predict", "predict depth and point clouds for images"),
    "export": ("plnet_plugin.evaluation.export", "export the depth network to ONNX or TorchScript"),
    "ablate": ("plnet_plugin.experiments.ablate_cli", "run the Table 3 ablation on the synthetic benchmark"),
}

#: exceptions reported as one line (a user's input, file or setting is wrong)
USER_ERRORS = (ValueError, OSError, ImportError)
#: optional dependency -> the extra that installs it
EXTRAS = {"onnx": "export", "onnxruntime": "export", "onnxscript": "export", "matplotlib": "plots",
          "h5py": "nyu", "scipy": "nyu", "tensorboard": "tensorboard"}


class CommandParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are the one line ``<prog>: error: <message>`` (exit 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


class HelpFormatter(argparse.HelpFormatter):
    """Appends ``(default: X)`` to every option's help unless the help already names its default,
    the default is ``None`` or suppressed, or the option is an on/off flag."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (
            "default" in text.lower()
            or action.default in (None, argparse.SUPPRESS)
            or action.nargs == 0
            or not action.option_strings
        ):
            return text
        return f"{text} (default: %(default)s)"


def debug() -> bool:
    """Whether ``PLNET_DEBUG`` asks for tracebacks."""
    return os.environ.get("PLNET_DEBUG", "") not in ("", "0")


def error_line(exc: BaseException) -> str:
    """An exception as one line: whitespace collapsed, a missing optional package names its extra,
    and of an error re-raised from a DataLoader worker (whose message carries the worker's
    traceback) only the original error is kept."""
    text = str(exc)
    if "Original Traceback" in text:
        last = [line.strip() for line in text.splitlines() if line.strip()][-1]
        name, _, message = last.partition(": ")
        text = message if message and "." in name and " " not in name else last
    text = " ".join(text.split()) or type(exc).__name__
    if isinstance(exc, ImportError) and exc.name:
        extra = EXTRAS.get(exc.name.split(".")[0])
        if extra:
            text += f" (install it with: pip install 'plnet-plugin[{extra}]')"
    return text


# ---------------------------------------------------------------------------- argument types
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


# ---------------------------------------------------------------------------- entry point
def build_parser() -> argparse.ArgumentParser:
    parser = CommandParser(prog="plnet", description="PLNet plane and line priors for monocular depth",
                           epilog="Errors are one line; PLNET_DEBUG=1 shows their traceback.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def command_parser(name: str) -> argparse.ArgumentParser:
    """The argument parser of sub-command ``name``."""
    module = importlib.import_module(COMMANDS[name][0])
    parser = CommandParser(prog=f"plnet {name}", description=COMMANDS[name][1], formatter_class=HelpFormatter)
    module.add_arguments(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        if argv and argv[0] not in ("-h", "--help"):
            parser.error(f"unknown command {argv[0]!r}; choose from {', '.join(COMMANDS)}")
        parser.print_help()
        return 0 if argv else 2
    prog = f"plnet {argv[0]}"
    previous = warnings.formatwarning
    if not debug():
        warnings.formatwarning = lambda message, *_, **__: f"{prog}: warning: {message}\n"
    try:
        args = command_parser(argv[0]).parse_args(argv[1:])
        args.command_line = shlex.join(["plnet", *argv])
        return int(importlib.import_module(COMMANDS[argv[0]][0]).main(args) or 0)
    except USER_ERRORS as exc:
        if debug():
            raise
        print(f"{prog}: error: {error_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C, or a run that saved its work on SIGINT / SIGTERM
        if debug():
            raise
        print(f"\n{prog}: {exc or 'interrupted'}", file=sys.stderr)
        return getattr(exc, "exit_status", 130)
    finally:
        warnings.formatwarning = previous


if __name__ == "__main__":
    sys.exit(main())
