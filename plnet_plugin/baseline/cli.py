"""``plnet train``: train the bundled baseline or PLNet (also ``python -m plnet_plugin train``).

Examples::

    plnet train                                   # PLNet on the synthetic set (generated on first use)
    plnet train --method baseline --steps 200 --out runs/base
    plnet train --dataset nyu --data /data/nyu --out runs/plnet3f            # the paper's schedule
    plnet train --config my.yaml --w-lc 0                                   # file + overrides
    plnet train --out runs/base --resume --steps 400                        # continue runs/base to step 400
    plnet train --method baseline --steps 200 --out runs/base --overwrite  # start runs/base afresh
    torchrun --nproc_per_node 2 -m plnet_plugin train --steps 100           # DDP

A run folder that already holds a run is refused unless ``--resume`` (continue it) or
``--overwrite`` (delete its files, start afresh) is given. A resumed run keeps the settings stored
with its checkpoint; only those of :data:`~plnet_plugin.baseline.resume.RESUMABLE_FIELDS` may be
given other values (:mod:`plnet_plugin.baseline.resume`). Ctrl-C or SIGTERM finish the current
step, save ``last.pt`` at it and exit 130 / 143 with one line; a batch that cannot be read saves
first and names the file.
"""

from __future__ import annotations

import argparse
import sys

from plnet_plugin.baseline.config import TrainConfig, add_config_arguments, given_values
from plnet_plugin.baseline.resume import resumable_flags, resume_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--config FILE``, ``--resume [PATH]``, ``--overwrite`` and one flag per ``TrainConfig`` field."""
    parser.add_argument("--config", metavar="FILE", default=None,
                        help="YAML or JSON file of TrainConfig fields; flags override it (default: none)")
    parser.add_argument(
        "--resume",
        nargs="?",
        const="last",
        default=None,
        metavar="PATH",
        help="continue from a checkpoint (default with no PATH: <out>/checkpoints/last.pt) with the settings "
             f"stored in it; only {resumable_flags()} may be given other values",
    )
    parser.add_argument("--overwrite", action="store_true",
                        help="start afresh in an --out that holds a run, deleting its checkpoints, metrics and config")
    parser.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    add_config_arguments(parser)


def describe(trainer) -> str:
    """One line saying what a trainer is about to train, on what, and where it writes."""
    cfg = trainer.cfg
    where = getattr(trainer.dataset, "root", None)
    data = f"{cfg.dataset}{f' ({where})' if where else ''}, {len(trainer.dataset)} clips of {cfg.frames} frames"
    steps = f"steps {trainer.step + 1}-{trainer.total_steps}" if trainer.step else f"{trainer.total_steps} steps"
    return (f"training {cfg.method} on {data}, at {cfg.height}x{cfg.width}, batch {cfg.batch_size}: {steps} "
            f"({trainer.steps_per_epoch} per epoch); checkpoints every {cfg.save_every} steps in "
            f"{trainer.ckpt_dir}")


def main(args: argparse.Namespace) -> int:
    """Run training. Exit status 0 when done, 1 when the non-finite guard stopped the run, 130 / 143
    after SIGINT / SIGTERM (``last.pt`` saved at the last completed step); bad settings, data or
    checkpoints raise, and ``plnet`` reports them in one line (exit 2)."""
    from plnet_plugin.baseline.interruption import TrainingInterrupted
    from plnet_plugin.baseline.trainer import NonFiniteLossError, Trainer

    given = given_values(args, args.config)
    config = resume_config(given, args.resume) if args.resume else TrainConfig.from_dict(given).resolve()
    if args.print_config:
        import yaml

        print(yaml.safe_dump(config.to_dict(), sort_keys=False), end="")
        return 0
    trainer = Trainer(config, resume=args.resume, overwrite=args.overwrite)
    if trainer.is_main:
        print(describe(trainer), file=sys.stderr)
    try:
        summary = trainer.train()
    except TrainingInterrupted as exc:
        if trainer.is_main:
            print(f"plnet train: {exc}", file=sys.stderr)
        return exc.exit_status
    except NonFiniteLossError as exc:
        print(f"plnet train: stopped: {exc}", file=sys.stderr)
        return 1
    if trainer.is_main:
        losses = ", ".join(f"{k}={v:.4g}" for k, v in summary["scalars"].items() if k.startswith("loss"))
        print(f"done: step {summary['step']} ({losses}); checkpoint {trainer.ckpt_dir / 'last.pt'}")
    return 0
