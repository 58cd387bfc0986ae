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
so, exit 130 or 143 after SIGTERM); warnings print as ``plnet <command>: warning: ...``. The
exceptions and their one-line form are :mod:`plnet_plugin.errors`; the argument types that check
values while the command line is parsed are :mod:`plnet_plugin.arguments`.
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import sys
import warnings

from plnet_plugin.errors import USER_ERRORS, debug, error_line

#: sub-command name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("plnet_plugin.experiments.demo_cli", "generate data, train baseline and PLNet briefly, compare them"),
    "synth": ("plnet_plugin.data.synth_cli", "render the embedded synthetic indoor video dataset"),
    "priors": ("plnet_plugin.priors.priors_cli", "cache superpixel and line label maps for a folder of images"),
    "train": ("plnet_plugin.baseline.cli", "train the bundled baseline or PLNet"),
    "eval": ("plnet_plugin.evaluation.eval_cli", "evaluate a checkpoint: depth, flatness, straightness"),
    "predict": ("plnet_plugin.evaluation.predict_cli", "predict depth and point clouds for images"),
    "export": ("plnet_plugin.evaluation.export_cli", "export the depth network to ONNX or TorchScript"),
    "ablate": ("plnet_plugin.experiments.ablate_cli", "run the Table 3 ablation on the synthetic benchmark"),
}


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
