"""``plnet train``: train the bundled baseline or PLNet (also ``python -m plnet_plugin train``).

Examples::

    plnet train                                   # PLNet on the synthetic set (generated on first use)
    plnet train --method baseline --max-steps 200 --out runs/base
    plnet train --dataset nyu --data /data/nyu --out runs/plnet3f            # the paper's schedule
    plnet train --config my.yaml --w-lc 0 --resume                          # file + overrides, resumed
    torchrun --nproc_per_node 2 -m plnet_plugin train --max-steps 100       # DDP
"""

from __future__ import annotations

import argparse
import sys

from plnet_plugin.baseline.config import add_config_arguments, config_from_args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--config FILE``, ``--resume [PATH]`` and one flag per ``TrainConfig`` field."""
    parser.add_argument("--config", metavar="FILE", default=None, help="YAML or JSON file of TrainConfig fields; flags override it (default: none)")
    parser.add_argument(
        "--resume",
        nargs="?",
        const="last",
        default=None,
        metavar="PATH",
        help="continue from a checkpoint (default with no PATH: <out>/checkpoints/last.pt)",
    )
    parser.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    add_config_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Run training; returns 0 on success, 1 when the non-finite guard stopped the run."""
    from plnet_plugin.baseline.checkpoint import CheckpointError
    from plnet_plugin.baseline.trainer import NonFiniteLossError, Trainer

    try:
        config = config_from_args(args, args.config)
    except (ValueError, FileNotFoundError) as exc:
        print(f"plnet train: error: {exc}", file=sys.stderr)
        return 2
    if args.print_config:
        import yaml

        print(yaml.safe_dump(config.to_dict(), sort_keys=False), end="")
        return 0
    try:
        trainer = Trainer(config, resume=args.resume)
        summary = trainer.train()
    except (CheckpointError, FileNotFoundError, ValueError) as exc:  # bad data, settings or checkpoint
        print(f"plnet train: error: {exc}", file=sys.stderr)
        return 2
    except NonFiniteLossError as exc:
        print(f"plnet train: stopped: {exc}", file=sys.stderr)
        return 1
    if trainer.is_main:
        losses = ", ".join(f"{k}={v:.4g}" for k, v in summary["scalars"].items() if k.startswith("loss"))
        print(f"done: step {summary['step']} ({losses}); checkpoint {trainer.ckpt_dir / 'last.pt'}")
    return 0
