"""The demo: train the bundled baseline and PLNet briefly on synthetic rooms and compare them.

1. render a small synthetic indoor video set (train and held-out test rooms) into ``OUT/data``;
2. train the baseline (Table 3's row (b): Monodepth2-style sigmoid disparity and L_ds, with
   PLNet's summed photometric loss) and PLNet (``method="plnet"``: planar head, L_cos, L_pc, L_lc;
   the head bounded to the baseline's depth range and started as a fronto-parallel plane, see
   :class:`~plnet_plugin.experiments.budget.DemoBudget`) for the same few steps from scratch, side
   by side;
3. evaluate both on the test rooms (``synthetic`` protocol of ``plnet eval``: depth, and flatness
   and straightness on the paper's pseudo instances and on the exact ground truth), beside a
   constant depth map, the untrained reference: perfectly flat, so a method's structure numbers
   count only once its AbsRel beats that column;
4. write ``OUT/demo.json``, ``OUT/demo.md`` (the side-by-side table) and the figures of
   :func:`~plnet_plugin.experiments.comparison_figures.demo_figures` in ``OUT/figures``.

Finished runs in ``OUT/runs`` whose stored config matches are reused, and each keeps only its
depth network's weights, ``OUT/runs/<method>/model.pt``
(:func:`~plnet_plugin.experiments.runs.train_run`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

from plnet_plugin.experiments.budget import DemoBudget
from plnet_plugin.experiments.comparison_figures import attach_rays, demo_figures
from plnet_plugin.experiments.runs import (
    evaluate_checkpoint,
    evaluate_reference,
    prepare_data,
    test_dataset,
    train_config,
    train_run,
)


def train_runs(configs: list, parallel_runs: int) -> list[Path]:
    """:func:`~plnet_plugin.experiments.runs.train_run` of every config, ``parallel_runs`` at a time in
    single-threaded processes (1: one after the other in this process); returns the weights files
    in order.

    A SIGINT or SIGTERM this process gets is passed on to the training processes (Ctrl-C reaches
    them from the terminal too); each saves its last completed step and stops, and once all have
    stopped this raises :class:`~plnet_plugin.baseline.interruption.TrainingInterrupted`. A run
    that fails says why in one line and this raises ``ValueError`` after the others finished.
    """
    if parallel_runs <= 1 or len(configs) <= 1:
        return [train_run(config) for config in configs]
    import multiprocessing
    import os

    from plnet_plugin.baseline.interruption import StopSignals, TrainingInterrupted

    context = multiprocessing.get_context("spawn")
    with StopSignals() as signals:
        for first in range(0, len(configs), parallel_runs):
            processes = [context.Process(target=_train_run_process, args=(config,))
                         for config in configs[first : first + parallel_runs]]
            for process in processes:
                process.start()
            passed_on = False
            while any(process.is_alive() for process in processes):
                for process in processes:
                    process.join(0.2)
                if signals.received and not passed_on:
                    for process in processes:
                        if process.is_alive():
                            os.kill(process.pid, signals.received)
                    passed_on = True
            codes = {Path(config.out).name: process.exitcode for config, process in zip(configs[first:], processes)}
            if signals.received or any(code in (130, 143) for code in codes.values()):
                signum = signals.received or max(code for code in codes.values() if code in (130, 143)) - 128
                raise TrainingInterrupted(signum, "interrupted; each run saved its last completed step; the same "
                                          "command continues them") from None
            failed = {name: code for name, code in codes.items() if code}
            if failed:
                raise ValueError(f"training failed: {failed} (exit status per run; each said why above)")
    return [Path(config.out) / "model.pt" for config in configs]


def _train_run_process(config) -> None:
    """One training process of :func:`train_runs`: one thread; an interruption or an error ends it
    with an exit status (130 / 143, or 2 after one line naming the run) instead of a traceback."""
    import sys

    import torch

    from plnet_plugin.baseline.interruption import TrainingInterrupted
    from plnet_plugin.errors import error_line

    torch.set_num_threads(1)
    try:
        train_run(config)
    except TrainingInterrupted as exc:
        sys.exit(exc.exit_status)
    except KeyboardInterrupt:
        sys.exit(130)
    except (ValueError, OSError) as exc:
        print(f"{config.out}: error: {error_line(exc)}", file=sys.stderr)
        sys.exit(2)


#: the two runs, shown in this order: (column title, TrainConfig method preset, overrides). The
#: baseline is Table 3's row (b): Monodepth2's sigmoid disparity head and L_ds with PLNet's summed
#: photometric loss, so the two columns differ only in the head and the priors
DEMO_RUNS = (("baseline", "baseline", {"photometric": "sum"}), ("PLNet", "plnet", {}))
#: the column of the untrained reference (:class:`~plnet_plugin.experiments.runs.ConstantDepth`)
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
    columns = [name for name, _, _ in DEMO_RUNS] + ([REFERENCE] if REFERENCE in results else [])
    lines = [(section, label, [results[name][a][b] for name in columns], lower)
             for section, label, (a, b), lower in TABLE_ROWS]
    for source in ("pseudo", "exact"):
        for kind, label, key in STRUCTURE_ROWS:
            values = [results[name][kind][source][key] for name in columns]
            lines.append((f"{kind} ({source})", label, values, True))
    return lines


def demo_table(results: dict[str, dict]) -> str:
    """The side-by-side Markdown table (baseline | PLNet | change [| constant depth])."""
    reference = REFERENCE in results
    head = "| metric | | " + " | ".join(name for name, _, _ in DEMO_RUNS) + " | PLNet vs baseline |"
    out = [head + (f" {REFERENCE} (untrained) |" if reference else ""), "|---" * (5 + reference) + "|"]
    for section, label, values, lower in table_lines(results):
        base, plnet = values[:2]
        change = (plnet - base) / base if base and math.isfinite(base) and math.isfinite(plnet) else float("nan")
        better = (change < 0) == lower if math.isfinite(change) and change != 0 else None
        mark = "" if better is None else (" (better)" if better else " (worse)")
        extra = f" {values[2]:.4f} |" if reference else ""
        out.append(f"| {section} | {label} | {base:.4f} | {plnet:.4f} | {change:+.1%}{mark} |{extra}")
    return "\n".join(out)


def demo_title(budget: DemoBudget) -> str:
    """The title printed above the table: what was trained, and with which camera motion."""
    motion = ("the rendered camera motion (--pose gt; the pose-network runs: docs/self_supervised.md)"
              if budget.pose == "gt" else "the pose network (self-supervised)")
    if budget.start_steps:
        return (f"plnet demo: a baseline trained {budget.start_steps} steps from scratch, then {budget.steps} more "
                f"steps as it is (baseline) and with PLNet's planar head and priors (PLNet), warping with {motion}")
    return f"plnet demo: baseline vs PLNet, {budget.steps} steps from scratch, warping with {motion}"


def run_demo(budget: DemoBudget, out: Path, progress: bool = True, examples: int = 2) -> dict:
    """Data, both trainings, both evaluations, table and figures; returns the demo's report."""
    tic = time.perf_counter()
    data = prepare_data(out / "data", budget, progress)
    seconds = {"data": time.perf_counter() - tic}
    results, kept = {}, {}
    K = test_dataset(data, budget)[0]["K"]
    configs = {method: train_config(overrides, budget.seed, budget, data, out / "runs" / method, progress,
                                    method=method, prior_warmup=budget.prior_warmup)
               for _, method, overrides in DEMO_RUNS}
    if budget.start_steps:
        start = time.perf_counter()
        _, method, overrides = DEMO_RUNS[0]
        weights = train_run(train_config(overrides, budget.seed, dataclasses.replace(budget, steps=budget.start_steps),
                                         data, out / "runs" / "start", progress, method=method))
        configs = {m: dataclasses.replace(config, init=str(weights)) for m, config in configs.items()}
        seconds["start"] = time.perf_counter() - start
    start = time.perf_counter()
    weights = train_runs(list(configs.values()), budget.parallel_runs)
    seconds["train"] = time.perf_counter() - start
    for name, method, _ in DEMO_RUNS:
        start = time.perf_counter()
        evaluation = evaluate_checkpoint(weights[list(configs).index(method)], data, budget, progress, examples=examples,
                                         prior_cache=out / "pseudo_labels")
        seconds[f"eval_{method}"] = time.perf_counter() - start
        kept[name] = [attach_rays(ex, K) for ex in evaluation.pop("examples")]
        evaluation.pop("per_image")
        results[name] = evaluation
    reference = evaluate_reference(data, budget, progress, prior_cache=out / "pseudo_labels")
    reference.pop("per_image")
    results[REFERENCE] = reference
    figures = demo_figures(kept, out / "figures")
    seconds["total"] = time.perf_counter() - tic
    report = {"budget": dataclasses.asdict(budget), "results": results, "seconds": seconds,
              "figures": [str(p) for p in figures], "table": demo_table(results)}
    (out / "demo.json").write_text(json.dumps(report, indent=2, default=float) + "\n")
    (out / "demo.md").write_text(f"# {demo_title(budget)}\n\n{report['table']}\n\nBudget: {report['budget']}\n")
    return report
