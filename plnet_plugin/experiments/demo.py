"""``plnet demo``: the whole pipeline in one command, on a fresh machine, with nothing downloaded.

1. render a small synthetic indoor video set (train and held-out test rooms) into ``OUT/data``;
2. train the bundled baseline (``--method baseline``: Monodepth2-style sigmoid disparity, L_ds,
   per-pixel minimum photometric loss with auto-masking) and PLNet (``--method plnet``: planar
   head, L_cos, L_pc, L_lc, summed photometric loss) for the same few steps from scratch;
3. evaluate both on the test rooms (``synthetic`` protocol of ``plnet eval``: depth, and flatness
   and straightness on the paper's pseudo instances and on the exact ground truth), beside a
   constant depth map, the untrained reference: perfectly flat, so a method's structure numbers
   count only once its AbsRel beats that column;
4. print the side-by-side table and write ``OUT/demo.json``, ``OUT/demo.md`` and the figures
   ``OUT/figures/demo_depth.png`` (RGB | depth | ground truth | error, baseline above PLNet),
   ``OUT/figures/demo_structure.png`` (plane / line deviation maps on exact instances) and
   ``OUT/figures/demo_points.png`` (point clouds, with matplotlib).

The default budget costs ~7.6 min of single-core CPU time (measured: 877 s wall with one thread
on a loaded shared machine; see ``docs/experiments.md``); progress bars show every stage. A second
call reuses the data and finished runs in ``OUT``. Example::

    plnet demo --out plnet_demo
    plnet demo --steps 2 --train-frames 12 --test-frames 2     # smoke test, seconds
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from plnet_plugin.evaluation.ablation import (
    AblationBudget,
    add_budget_arguments,
    attach_rays,
    evaluate_checkpoint,
    evaluate_reference,
    point_cloud_figure,
    prepare_data,
    test_dataset,
    train_config,
    train_run,
)

#: the two methods, shown in this order: (column title, TrainConfig method preset)
METHODS = (("baseline", "baseline"), ("PLNet", "plnet"))
#: the column of the untrained reference (:class:`~plnet_plugin.evaluation.ablation.ConstantDepth`)
REFERENCE = "constant depth"

#: rows of the printed table: (section, label, key into the results, lower is better)
TABLE_ROWS = (
    ("depth", "AbsRel", ("depth", "abs_rel"), True),
    ("depth", "RMSE (m)", ("depth", "rmse"), True),
    ("depth", "δ<1.25", ("depth", "a1"), False),
)
STRUCTURE_ROWS = (
    ("flatness", "plane Avg Dev (m)", "avg_dev"),
    ("flatness", "R_plane", "ratio"),
    ("straightness", "line Avg Dev (m)", "avg_dev"),
    ("straightness", "R_line", "ratio"),
)


def table_lines(results: dict[str, dict]) -> list[tuple[str, str, list[float], bool]]:
    """(section, metric, values per column, lower is better) for every row of the demo table; the
    columns are the methods, then the constant-depth reference when ``results`` has it."""
    columns = [name for name, _ in METHODS] + ([REFERENCE] if REFERENCE in results else [])
    lines = [(section, label, [results[name][a][b] for name in columns], lower)
             for section, label, (a, b), lower in TABLE_ROWS]
    for source in ("pseudo", "exact"):
        for kind, label, key in STRUCTURE_ROWS:
            values = [results[name][kind][source][key] for name in columns]
            lines.append((f"{kind} ({source})", label, values, True))
    return lines


def format_table(results: dict[str, dict]) -> str:
    """The side-by-side Markdown table (baseline | PLNet | change [| constant depth])."""
    reference = REFERENCE in results
    head = "| metric | | " + " | ".join(name for name, _ in METHODS) + " | PLNet vs baseline |"
    out = [head + (f" {REFERENCE} (untrained) |" if reference else ""), "|---" * (5 + reference) + "|"]
    for section, label, values, lower in table_lines(results):
        base, plnet = values[:2]
        change = (plnet - base) / base if base and math.isfinite(base) and math.isfinite(plnet) else float("nan")
        better = (change < 0) == lower if math.isfinite(change) and change != 0 else None
        mark = "" if better is None else (" (better)" if better else " (worse)")
        extra = f" {values[2]:.4f} |" if reference else ""
        out.append(f"| {section} | {label} | {base:.4f} | {plnet:.4f} | {change:+.1%}{mark} |{extra}")
    return "\n".join(out)


def _titled(strip: np.ndarray, title: str) -> np.ndarray:
    """A figure strip with a white title bar above it."""
    import cv2

    bar = np.full((18, strip.shape[1], 3), 255, dtype=np.uint8)
    cv2.putText(bar, title, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([bar, strip], axis=0)


def save_figures(examples: dict[str, list[dict]], folder: Path) -> list[Path]:
    """Depth strips and deviation maps of the kept test images, baseline above PLNet per image."""
    from plnet_plugin.evaluation.report import depth_figure, structure_figure, write_png

    depth_rows, structure_rows = [], []
    for i in range(min(len(v) for v in examples.values())):
        for name, _ in METHODS:
            ex = examples[name][i]
            # the figure helpers write their titles into the image they get: hand them copies
            depth_rows.append(_titled(depth_figure(ex["rgb"].copy(), ex["pred"], ex["gt"], ex["valid"]),
                                      f"{name}: {ex['name']}"))
            structure_rows.append(_titled(structure_figure(ex["rgb"].copy(), ex["plane_dev_exact"],
                                                           ex["line_dev_exact"]), f"{name}: {ex['name']}"))
    written = [write_png(folder / "demo_depth.png", np.concatenate(depth_rows, axis=0)),
               write_png(folder / "demo_structure.png", np.concatenate(structure_rows, axis=0))]
    points = point_cloud_figure({name: examples[name][0] for name, _ in METHODS}, folder / "demo_points.png")
    return written + ([points] if points is not None else [])


def run_demo(budget: AblationBudget, out: Path, progress: bool = True, examples: int = 2) -> dict:
    """Data, both trainings, both evaluations, table and figures; returns the demo's report."""
    tic = time.perf_counter()
    data = prepare_data(out / "data", budget, progress)
    seconds = {"data": time.perf_counter() - tic}
    results, kept = {}, {}
    K = test_dataset(data, budget)[0]["K"]
    for name, method in METHODS:
        start = time.perf_counter()
        config = train_config({}, budget.seeds[0], budget, data, out / "runs" / method, progress, method=method)
        checkpoint = train_run(config)
        seconds[f"train_{method}"] = time.perf_counter() - start
        start = time.perf_counter()
        evaluation = evaluate_checkpoint(checkpoint, data, budget, progress, examples=examples,
                                         prior_cache=out / "pseudo_labels")
        seconds[f"eval_{method}"] = time.perf_counter() - start
        kept[name] = [attach_rays(ex, K) for ex in evaluation.pop("examples")]
        evaluation.pop("per_image")
        results[name] = evaluation
    reference = evaluate_reference(data, budget, progress, prior_cache=out / "pseudo_labels")
    reference.pop("per_image")
    results[REFERENCE] = reference
    figures = save_figures(kept, out / "figures")
    seconds["total"] = time.perf_counter() - tic
    report = {"budget": dataclasses.asdict(budget), "results": results, "seconds": seconds,
              "figures": [str(p) for p in figures], "table": format_table(results)}
    (out / "demo.json").write_text(json.dumps(report, indent=2, default=float) + "\n")
    (out / "demo.md").write_text(f"# plnet demo\n\n{report['table']}\n\nBudget: {report['budget']}\n")
    return report


def add_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = DEMO_BUDGET
    parser.add_argument("--out", type=Path, default=Path("plnet_demo"), help="output folder (default plnet_demo)")
    add_budget_arguments(parser, defaults)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="auto", help="cpu, cuda or auto")


#: the default demo budget (~7.6 min of single-core CPU time, see docs/experiments.md)
DEMO_BUDGET = AblationBudget(steps=250, batch_size=4, lr=1e-4, seeds=(0,), train_scenes=4, train_frames=60,
                             test_scenes=2, test_frames=10)


def main(args: argparse.Namespace) -> int:
    try:
        budget = dataclasses.replace(DEMO_BUDGET, steps=args.steps, height=args.height, width=args.width,
                                     batch_size=args.batch_size, lr=args.lr, seeds=(args.seed,),
                                     train_scenes=args.train_scenes, train_frames=args.train_frames,
                                     test_scenes=args.test_scenes, test_frames=args.test_frames,
                                     frame_step=args.frame_step, pose=args.pose,
                                     disparity_range=tuple(args.disparity_range), device=args.device)
    except ValueError as exc:
        print(f"plnet demo: error: {exc}", file=sys.stderr)
        return 2
    report = run_demo(budget, args.out, args.progress)
    print(f"\n{report['table']}\n")
    print(f"figures: {', '.join(report['figures'])}")
    print(f"results: {args.out / 'demo.json'} ({report['seconds']['total']:.0f} s)")
    return 0
