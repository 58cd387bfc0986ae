"""``plnet demo``: the whole pipeline in one command, on a fresh machine, with nothing downloaded.

A thin command line over :func:`plnet_plugin.experiments.demo.run_demo`: the flags build a
:class:`~plnet_plugin.experiments.budget.DemoBudget`; it renders the data, trains the baseline and
PLNet, evaluates both beside a constant depth map, prints the side-by-side table and writes
``OUT/demo.json``, ``OUT/demo.md`` and ``OUT/figures/``, and ends with the list of what it wrote
where. Of each run it keeps the depth network's weights (``OUT/runs/<method>/model.pt``, no
optimiser state). Progress bars show every stage; a second call reuses the data and the finished
runs in ``OUT`` whose stored config matches, and retrains the others. Example::

    plnet demo --out plnet_demo
    plnet demo --steps 2 --train-frames 12 --test-frames 2     # smoke test, seconds
"""

from __future__ import annotations

import argparse
from pathlib import Path

from plnet_plugin.experiments.budget import DemoBudget
from plnet_plugin.experiments.budget_cli import add_budget_arguments, budget_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from plnet_plugin.arguments import device, int_at_least, output_dir

    defaults = DemoBudget()
    parser.add_argument("--out", type=output_dir, default=Path("plnet_demo"),
                        help="output folder: data, runs, figures, demo.json and demo.md")
    add_budget_arguments(parser, defaults)
    parser.add_argument("--seed", type=int_at_least(0), default=defaults.seed, help="training seed of both methods")
    parser.add_argument("--device", type=device, default=defaults.device, help="cpu, cuda, cuda:N or auto")
    parser.add_argument("--prior-warmup", type=int_at_least(0), default=defaults.prior_warmup,
                        help="steps over which PLNet's L_pc and L_lc ramp up from 0")
    parser.add_argument("--parallel-runs", type=int_at_least(1), default=defaults.parallel_runs,
                        help="trainings run side by side, one single-threaded process each")
    parser.add_argument("--start-steps", type=_steps_or_none, default=defaults.start_steps, metavar="N|none",
                        help="fine-tune: the baseline first trains N steps from scratch, then both methods continue "
                             "--steps more from its weights (PLNet on --planar-param disparity); none: both from "
                             f"scratch (default: {defaults.start_steps or 'none'})")


def _steps_or_none(text: str) -> int | None:
    """``--start-steps``: a step count >= 1, or ``none``."""
    from plnet_plugin.arguments import int_at_least

    return None if text.strip().lower() == "none" else int_at_least(1)(text)


def _size(path: Path) -> int:
    return path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def written_lines(out: Path, report: dict) -> list[str]:
    """What the demo wrote where, with sizes: one line per output."""
    items = [(out / "data", "the rendered train and test rooms"),
             *((out / "runs" / method / "model.pt", f"{method}: depth network weights and config (no optimiser state)")
               for method in ("start", "baseline", "plnet")),
             (out / "pseudo_labels", "superpixel and line labels of the test images"),
             *((Path(p), "figure") for p in report["figures"]),
             (out / "demo.json", "every number of the comparison"), (out / "demo.md", "the table")]
    return [f"  {path}  {_size(path) / 1e6:.1f} MB  {what}" for path, what in items if path.exists()]


def main(args: argparse.Namespace) -> int:
    from plnet_plugin.experiments.demo import demo_title, run_demo

    budget = DemoBudget(**budget_arguments(args), seed=args.seed, device=args.device,
                        prior_warmup=args.prior_warmup, parallel_runs=args.parallel_runs,
                        start_steps=args.start_steps)
    report = run_demo(budget, args.out, args.progress)
    print(f"\n{demo_title(budget)}\n\n{report['table']}\n")
    print(f"wrote {_size(args.out) / 1e6:.0f} MB to {args.out} in {report['seconds']['total']:.0f} s:")
    print("\n".join(written_lines(args.out, report)))
    return 0
