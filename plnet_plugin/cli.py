"""The ``plnet`` command line: one entry point, one sub-command per module.

Each sub-command lives in the module that owns the work and exposes two functions,
``add_arguments(parser)`` and ``main(args) -> int``; ``args.command_line`` holds the command as
typed (``plnet ablate ...``), for a sub-command that records it with its results. Modules are
imported only when their sub-command runs, so ``plnet --help`` stays fast and a missing optional
extra only affects the command that needs it.
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import sys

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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="plnet", description="PLNet plane and line priors for monocular depth")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        if argv and argv[0] not in ("-h", "--help"):
            parser.error(f"unknown command {argv[0]!r}; choose from {', '.join(COMMANDS)}")
        parser.print_help()
        return 0 if argv else 2
    name = argv[0]
    module = importlib.import_module(COMMANDS[name][0])
    sub = argparse.ArgumentParser(prog=f"plnet {name}", description=COMMANDS[name][1])
    module.add_arguments(sub)
    args = sub.parse_args(argv[1:])
    args.command_line = shlex.join(["plnet", *argv])
    return int(module.main(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
