"""Fine-tuning a trained network with the priors: does the depth get better, and the geometry flatter?

One start, a row-(b) network trained self-supervised under the ablation's budget (the run of
``plnet ablate --rows b --seeds S --steps 1200 --prior-warmup 600 --work WORK``, reused from WORK
when it is there), continues for ``--steps`` more steps in three arms, each from the start's
weights with the same seeds, hence the same batches. ``--pose start`` (default) continues the
start's pose network too (``plnet train --init WORK/runs/b_seedS/model.pt --init-pose
WORK/runs/b_seedS/pose.pt``; runs in ``WORK/finetune_start_pose``); ``--pose fresh`` starts a new
pose network in every arm, as from a depth network published without its pose network (runs in
``WORK/finetune``). ``--pose-refine N`` sets the arms' direct alignment (runs in that folder with
``_pose_refineN``): with 0 the warp takes the pose network's motion, which does not depend on the
depth that the priors shape. ``--motion start`` warps every arm with the motion of the frozen
start instead (``plnet train --motion-from WORK/runs/b_seedS/model.pt``: the start's pose network
refined on the start's depth, :mod:`plnet_plugin.baseline.motion_reference`), a motion as good as
the start's that the priors cannot move (runs in that folder with ``_motion_start``).
``--keep-depth-spread`` gives the arms with L_pc and L_lc ``TrainConfig.keep_depth_spread``
(:mod:`plnet_plugin.baseline.spread_projection`; their runs in that folder with ``_keep_spread``,
the control's where it was); with ``--spread-reference motion`` (and ``--motion start``) what
they keep is the slope of their log depth against the frozen start's (``_keep_spread_motion``).
``--w-lc W`` sets L_lc's weight in the arms with priors (runs with ``_wlcW``; the control reused):

- ``control``: row (b) continued (disparity head, L_pe + L_ds);
- ``d``: the same disparity head plus L_pc and L_lc (Table 3 row (d)), what ``with_priors`` and
  the Monodepth2 adapter add to a user's network;
- ``planar``: the planar head of ``--planar-param disparity`` with L_cos, L_pc and L_lc (row (l)),
  whose first prediction is the start's depth exactly (``PlanarHead.from_disparity_conv``);
- ``e`` and ``f`` (only with ``--arms``): that planar head with L_pe alone, and with L_cos, which
  split the planar arm's cost into the head's, L_cos's and L_pc/L_lc's.

Every run and the start are evaluated on the 32 held-out rooms under both protocols. Writes
``OUT/NAME.json`` (``start``: the start's rows; ``arms``: {arm: per-seed rows}; ``budget``,
``command``, ``machine``) and ``OUT/NAME.md``. Example, the runs split over two single-threaded processes that
share WORK, then one call that evaluates them all::

    OMP_NUM_THREADS=1 python benchmarks/finetune_priors.py --work WORK --arms control d --train-only &
    OMP_NUM_THREADS=1 python benchmarks/finetune_priors.py --work WORK --arms planar --train-only
    OMP_NUM_THREADS=1 python benchmarks/finetune_priors.py --work WORK --steps 200 --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
import time
from pathlib import Path

from plnet_plugin.arguments import int_at_least, positive_float
from plnet_plugin.experiments.ablation import row_config, run_folder_name
from plnet_plugin.experiments.budget import AblationBudget
from plnet_plugin.experiments.rows import PROTOCOLS, ROWS, ablation_table, relative_change, result_rows
from plnet_plugin.experiments.runs import (evaluate_checkpoint, machine, prepare_data, recorded_command,
                                           train_config, train_run)
from plnet_plugin.line_sides import LINE_SIDES

#: arm -> the Table 3 row it continues as; ``e`` and ``f`` split the planar arm's cost into its
#: head (L_pe alone) and L_cos
ARMS = {"control": "b", "d": "d", "planar": "l", "e": "e", "f": "f"}
#: the arms run without ``--arms``
DEFAULT_ARMS = ("control", "d", "planar")
LABELS = {"start": "start: (b) after the start's steps", "control": "control: (b) continued",
          "d": "(d): disparity head + L_pc + L_lc", "planar": "planar: PlanarHead (disparity) + L_cos + L_pc + L_lc",
          "e": "(e): PlanarHead (disparity), L_pe only", "f": "(f): PlanarHead (disparity) + L_cos"}


#: --pose -> the folder under WORK of the fine-tuning runs
RUN_FOLDERS = {"start": "finetune_start_pose", "fresh": "finetune"}


def arm_config(arm: str, seed: int, tune: AblationBudget, data: Path, work: Path, start: Path, prior_warmup: int,
               progress: bool = True, pose: str = "start", motion: str = "own", spread_reference: str = "own",
               w_lc: float | None = None):
    """The resolved TrainConfig of one fine-tuning run: the arm's Table 3 row under ``tune`` (whose
    ``planar_param`` the planar arm takes), started from the depth weights ``start`` and, with
    ``pose`` ``"start"``, from the pose network beside them (``pose.pt``); with ``motion``
    ``"start"`` the warp takes the frozen start's motion (``motion_from``); ``w_lc`` (None: the
    row's 0.5) is L_lc's weight in the arms with priors; ``tune.line_sides`` reaches the arms with
    L_lc."""
    overrides = {**ROWS[ARMS[arm]], "init": str(start)}
    consistency = bool(overrides["w_pc"] or overrides["w_lc"])
    line_weight = w_lc is not None and bool(overrides["w_lc"])
    if line_weight:
        overrides["w_lc"] = w_lc
    split = tune.line_sides != "both" and bool(overrides["w_lc"])
    if pose == "start":
        overrides["init_pose"] = str(start.parent / "pose.pt")
    if motion == "start":
        overrides["motion_from"] = str(start)
    kept = tune.keep_depth_spread and consistency
    if kept:
        overrides |= {"keep_depth_spread": True, "spread_reference": spread_reference}
    folder = (RUN_FOLDERS[pose] + ("" if tune.pose_refine is None else f"_pose_refine{tune.pose_refine}")
              + ("_motion_start" if motion == "start" else "")
              + ("_keep_spread" if kept else "") + (f"_{spread_reference}" if kept and spread_reference != "own" else "")
              + (f"_wlc{w_lc:g}" if line_weight else "") + (f"_sides-{tune.line_sides}" if split else ""))
    return train_config(overrides, seed, tune, data, work / folder / f"{arm}_seed{seed}", progress,
                        prior_warmup=prior_warmup)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work", type=Path, required=True, help="data, the start run and the fine-tuned runs")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results"), help="where the results go")
    parser.add_argument("--name", default="finetune_priors", help="file name stem of the results")
    parser.add_argument("--steps", type=int, default=200, help="fine-tuning steps of every arm")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="fine-tuning seeds")
    parser.add_argument("--arms", nargs="+", choices=list(ARMS), default=list(DEFAULT_ARMS),
                        help="arms to run (default: %(default)s)")
    parser.add_argument("--start-steps", type=int, default=1200, help="steps of the start run (row (b))")
    parser.add_argument("--start-seed", type=int, default=0, help="seed of the start run")
    parser.add_argument("--prior-warmup", type=int, default=0,
                        help="steps over which L_pc and L_lc ramp up from 0 in the fine-tuning arms that have them")
    parser.add_argument("--pose", choices=list(RUN_FOLDERS), default="start",
                        help="the arms' pose network: the start's (default) or a fresh one")
    parser.add_argument("--pose-refine", type=int_at_least(0), default=None, metavar="N",
                        help="direct-alignment iterations per level in the arms (default: the start's, the synthetic "
                             "preset's 5; 0 warps with the pose network's motion, which does not see the depth; runs "
                             "in a folder of their own)")
    parser.add_argument("--motion", choices=("own", "start"), default="own",
                        help="the motion the arms warp with: each arm's own (its pose network refined on its depth; "
                             "default) or the frozen start's (--motion-from the start's model.pt)")
    parser.add_argument("--keep-depth-spread", action="store_true",
                        help="the arms with L_pc and L_lc may not lower the depth's spread through them "
                             "(TrainConfig.keep_depth_spread; runs in a folder of their own)")
    parser.add_argument("--spread-reference", choices=("own", "motion"), default="own",
                        help="with --keep-depth-spread: keep the arms' own log-depth spread (default) or, with "
                             "--motion start, the slope of their log depth against the frozen start's")
    parser.add_argument("--w-lc", type=positive_float, default=None, metavar="W",
                        help="L_lc's weight in the arms with priors (default: the row's, 0.5); runs in that folder "
                             "with _wlcW")
    parser.add_argument("--line-sides", choices=LINE_SIDES, default="both",
                        help="where the arms with L_lc draw its sets: anywhere in a line's support (default, the "
                             "paper) or on one side of the line at a time (TrainConfig.line_sides; runs in that "
                             "folder with _sides-split)")
    parser.add_argument("--train-only", action="store_true",
                        help="train the start and the listed runs, evaluate nothing and write no results (to split "
                             "the runs over processes that share --work; a last call without it evaluates them)")
    parser.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bars")
    args = parser.parse_args(argv)
    tic = time.perf_counter()
    budget = AblationBudget(steps=args.start_steps, seeds=(args.start_seed,), prior_warmup=600)
    data = prepare_data(args.work / "data", budget, args.progress)
    labels = args.work / "pseudo_labels"
    start = train_run(row_config("b", args.start_seed, budget, data,
                                 args.work / "runs" / run_folder_name("b", args.start_seed, budget), args.progress),
                      keep_pose=args.pose == "start" or args.motion == "start")
    tune = dataclasses.replace(budget, steps=args.steps, seeds=tuple(args.seeds), planar_param="disparity",
                               pose_refine=args.pose_refine, keep_depth_spread=args.keep_depth_spread,
                               line_sides=args.line_sides)
    configs = {(arm, seed): arm_config(arm, seed, tune, data, args.work, start, args.prior_warmup, args.progress,
                                       args.pose, args.motion, args.spread_reference, args.w_lc)
               for seed in args.seeds for arm in args.arms}
    if args.train_only:
        for config in configs.values():
            train_run(config)
        return 0
    report = {"start": result_rows(evaluate_checkpoint(start, data, budget, args.progress, prior_cache=labels),
                                   row="start", seed=args.start_seed),
              "arms": {}, "command": recorded_command("python benchmarks/finetune_priors.py " + shlex.join(argv or sys.argv[1:]),
                                          WORK=args.work, OUT=args.out),
              "start_run": {"row": "b", "seed": args.start_seed, "steps": args.start_steps},
              "finetune": {"steps": args.steps, "seeds": args.seeds, "prior_warmup": args.prior_warmup,
                           "init": "WORK/runs/b_seed%d/model.pt" % args.start_seed, "pose": args.pose,
                           "pose_refine": args.pose_refine, "motion": args.motion,
                           "keep_depth_spread": args.keep_depth_spread, "spread_reference": args.spread_reference,
                           "w_lc": args.w_lc, "line_sides": args.line_sides}}
    report["budget"] = dataclasses.asdict(tune)
    report["machine"] = machine()
    for (arm, seed), config in configs.items():
        evaluation = evaluate_checkpoint(train_run(config), data, tune, args.progress, prior_cache=labels)
        report["arms"].setdefault(arm, []).extend(result_rows(evaluation, row=arm, seed=seed))
    rows = report["start"] + [r for arm in report["arms"].values() for r in arm]
    report["relative_change_vs_control"] = {
        arm: {p: relative_change(rows, p, base="control", other=arm) for p in PROTOCOLS}
        for arm in report["arms"] if arm != "control"}
    report["seconds"] = time.perf_counter() - tic
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{args.name}.json").write_text(json.dumps(report, indent=2) + "\n")
    pose = "the start pose network" if args.pose == "start" else "a fresh pose network"
    if args.pose_refine is not None:
        pose += f" ({args.pose_refine} direct-alignment iterations)"
    if args.motion == "start":
        pose += ", warped with the frozen start's motion"
    if args.keep_depth_spread:
        pose += ("; L_pc and L_lc may not lower the depth's spread (keep_depth_spread)" if args.spread_reference == "own"
                 else "; L_pc and L_lc may not lower the slope of the depth against the start's (keep_depth_spread, "
                      "spread_reference motion)")
    if args.w_lc is not None:
        pose += f"; L_lc's weight {args.w_lc:g}"
    if args.line_sides != "both":
        pose += "; L_lc's sets on one side of each line (line_sides split)"
    priors = f"ramped in over {args.prior_warmup} steps" if args.prior_warmup else "at full weight from the first step"
    text = [f"# Fine-tuning a trained (b) network with the priors\n\nCommand: `{report['command']}`\n",
            f"Start: row (b), seed {args.start_seed}, {args.start_steps} steps; every arm continues {args.steps} steps "
            f"from its depth weights and {pose}, seeds {args.seeds}, L_pc / L_lc {priors}.\n"]
    for protocol in PROTOCOLS:
        text.append(f"## {protocol} instances\n\n{ablation_table(rows, protocol, LABELS)}\n")
        for arm, change in report["relative_change_vs_control"].items():
            text.append(f"{arm} vs control: " + ", ".join(f"{k} {v:+.1%}" for k, v in change[protocol].items()) + "\n")
    (args.out / f"{args.name}.md").write_text("\n".join(text))
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
