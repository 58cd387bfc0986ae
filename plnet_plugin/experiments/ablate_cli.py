"""``plnet ablate``: the paper's Table 3 ablation on the synthetic benchmark.

A thin command line over :func:`plnet_plugin.experiments.ablation.run_ablation`: the flags build an
:class:`~plnet_plugin.experiments.budget.AblationBudget`, the results go to ``--out`` (default
``benchmarks/results``) and the runs and data to ``--work``. Example::

    plnet ablate --rows b d e f l --seeds 0 1 2 --steps 1200 --prior-warmup 600 --pose net --name ablation_selfsup
    plnet ablate --camera handheld --pose gt --disparity-range 0.5 20 --prior-warmup 400 --steps 800 --seeds 0 1 2 3

The first is the self-supervised ablation (pose network, walking camera; docs/self_supervised.md),
the second the committed run with the rendered camera motion (docs/experiments.md, which explains
the control ``--pose gt`` and the warm-up of L_pc and L_lc, ``--prior-warmup``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from plnet_plugin.baseline.config import add_config_arguments
from plnet_plugin.experiments.budget import AblationBudget
from plnet_plugin.experiments.budget_cli import add_budget_arguments, budget_arguments
from plnet_plugin.experiments.rows import DEFAULT_ROWS, PROTOCOLS, ROWS, ablation_table
from plnet_plugin.line_sides import LINE_SIDES

#: the TrainConfig fields of the pose-network path that every run of the ablation shares, as
#: ``plnet train``'s flags (not given: the synthetic preset)
POSE_PATH = ("normalise_depth", "pose_translation_scale", "pose_refine")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from plnet_plugin.arguments import device, int_at_least, output_dir, positive_float

    defaults = AblationBudget()
    parser.add_argument("--out", type=output_dir, default=Path("benchmarks/results"), help="where the results go")
    parser.add_argument("--work", type=output_dir, default=Path("runs/ablation"), help="data and run folders")
    parser.add_argument("--rows", nargs="+", default=list(DEFAULT_ROWS), choices=list(ROWS),
                        help="Table 3 rows to run (default: all but c)")
    parser.add_argument("--seeds", type=int_at_least(0), nargs="+", default=list(defaults.seeds), help="training seeds")
    add_budget_arguments(parser, defaults)
    parser.add_argument("--test-images", type=int_at_least(1), default=None,
                        help="evaluate the first N test frames only (default: all)")
    parser.add_argument("--device", type=device, default=defaults.device, help="cpu, cuda, cuda:N or auto")
    parser.add_argument("--prior-warmup", type=int_at_least(0), default=defaults.prior_warmup,
                        help="steps over which L_pc and L_lc ramp up from 0 in the rows that have them "
                             "(0 = the paper: on from the start)")
    parser.add_argument("--plugin", dest="plugins", action="append", default=[],
                        help="extra plugin module for every run (repeatable), e.g. gt_prior_labels (default: none)")
    parser.add_argument("--prior-scale", type=positive_float, default=defaults.prior_scale,
                        help="multiply the weights of PLNet's priors (L_cos on the planar head, L_pc, L_lc) in every "
                             "row that has them (default 1: the paper's 0.2, 2.0, 0.5); such runs keep folders of "
                             "their own in WORK")
    parser.add_argument("--hold-depth-contrast", action="store_true",
                        help="L_pc and L_lc cannot squeeze each image's depth contrast in the rows that have them "
                             "(TrainConfig.hold_depth_contrast; default off: the paper); such runs keep folders of "
                             "their own in WORK")
    parser.add_argument("--keep-depth-spread", action="store_true",
                        help="L_pc's and L_lc's weight gradient may not lower the predicted depth's spread in the rows "
                             "that have them (TrainConfig.keep_depth_spread; default off: the paper); such runs keep "
                             "folders of their own in WORK")
    parser.add_argument("--line-sides", choices=list(LINE_SIDES), default=defaults.line_sides,
                        help="where the rows with L_lc draw its sets: both, anywhere in a line's support (the paper), "
                             "or split, on one side of each line at a time (TrainConfig.line_sides); such runs keep "
                             "folders of their own in WORK")
    parser.add_argument("--lr-decay-epochs", type=int_at_least(1), nargs="+", default=list(defaults.lr_decay_epochs),
                        help="multiply the learning rate by 0.1 after each of these epochs in every run (default: "
                             "constant; the paper decays after 15 of 20 epochs); such runs keep folders of their own "
                             "in WORK")
    add_config_arguments(parser, POSE_PATH)
    parser.add_argument("--motion-row", choices=list(ROWS), default=None,
                        help="warp every run with the frozen motion of this row's run of the same seed (trained first "
                             "where WORK lacks it): one motion for all rows that the priors cannot move (default: "
                             "each run its own)")
    parser.add_argument("--name", default="ablation_synthetic",
                        help="file name stem of the results: NAME.json, NAME.md, NAME_points.png")
    parser.add_argument("--note", default="", help="a remark stored with the results, e.g. 'smoke run' (default: none)")


def main(args: argparse.Namespace) -> int:
    """Run the ablation of ``args``; ``args.command_line`` (the command as typed, with WORK and
    OUT for the folders) is recorded."""
    from plnet_plugin.experiments.ablation import run_ablation
    from plnet_plugin.experiments.runs import recorded_command

    budget = AblationBudget(**budget_arguments(args), seeds=tuple(args.seeds), test_images=args.test_images,
                            device=args.device, prior_warmup=args.prior_warmup, plugins=tuple(args.plugins),
                            motion_row=args.motion_row, prior_scale=args.prior_scale,
                            hold_depth_contrast=args.hold_depth_contrast,
                            keep_depth_spread=args.keep_depth_spread, line_sides=args.line_sides,
                            lr_decay_epochs=tuple(args.lr_decay_epochs),
                            **{name: getattr(args, name, None) for name in POSE_PATH})
    report = run_ablation(budget, args.out, args.work, tuple(args.rows), args.progress,
                          recorded_command(getattr(args, "command_line", ""), WORK=args.work, OUT=args.out),
                          args.note, args.name)
    for protocol in PROTOCOLS:
        print(f"\n{protocol} instances\n{ablation_table(report['rows'], protocol)}")
    print(f"\nwrote {args.out / (args.name + '.json')} ({report['seconds']['total']:.0f} s)")
    return 0
