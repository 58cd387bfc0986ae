"""``plnet demo``: the whole pipeline in one command, on a fresh machine, with nothing downloaded.

A thin command line over :func:`plnet_plugin.experiments.demo.run_demo`: the flags build a
:class:`~plnet_plugin.experiments.budget.DemoBudget`; it renders the data, trains the baseline and
PLNet, evaluates both beside a constant depth map, prints the side-by-side table and writes
``OUT/demo.json``, ``OUT/demo.md`` and ``OUT/figures/``. Progress bars show every stage; a second
call reuses the data and finished runs in ``OUT``. Example::

    plnet demo --out plnet_demo
    plnet demo --steps 2 --train-frames 12 --test-frames 2     # smoke test, seconds
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from plnet_plugin.experiments.budget import DemoBudget, add_budget_arguments, budget_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = DemoBudget()
    parser.add_argument("--out", type=Path, default=Path("plnet_demo"), help="output folder (default plnet_demo)")
    add_budget_arguments(parser, defaults)
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument("--device", default=defaults.device, help="cpu, cuda or auto")
    parser.add_argument("--prior-warmup", type=int, default=defaults.prior_warmup,
                        help="steps over which PLNet's L_pc and L_lc ramp up from 0")
    parser.add_argument("--workers", type=int, default=defaults.workers,
                        help="trainings run side by side, one single-threaded process each")


def main(args: argparse.Namespace) -> int:
    from plnet_plugin.experiments.demo import demo_title, run_demo

    try:
        budget = DemoBudget(**budget_arguments(args), seed=args.seed, device=args.device,
                            prior_warmup=args.prior_warmup, workers=args.workers)
    except ValueError as exc:
        print(f"plnet demo: error: {exc}", file=sys.stderr)
        return 2
    report = run_demo(budget, args.out, args.progress)
    print(f"\n{demo_title(budget)}\n\n{report['table']}\n")
    print(f"figures: {', '.join(report['figures'])}")
    print(f"results: {args.out / 'demo.json'} ({report['seconds']['total']:.0f} s)")
    return 0
