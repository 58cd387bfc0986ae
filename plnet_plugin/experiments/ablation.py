"""The paper's Table 3 ablation on the synthetic benchmark (``plnet ablate``).

Every row of :data:`~plnet_plugin.experiments.rows.ROWS` is trained with the same
:class:`~plnet_plugin.experiments.budget.AblationBudget` on the synthetic train split, once per
seed, and evaluated with :func:`plnet_plugin.evaluation.loop.evaluate_model` on the held-out
test split under the ``synthetic`` protocol, which scores flatness and straightness on two
instance sources: the paper's *pseudo* instances (superpixels and LSD lines of each test image)
and the *exact* ground-truth planes and segments. The constant-depth reference row is evaluated
beside them.

Outputs (in ``out``, file names starting with ``name``, default ``ablation_synthetic``): ``ablation_synthetic.json`` (``{"rows": [{"row", "seed", "protocol",
"abs_rel", "rmse", "a1", "plane_avg_dev", "plane_ratio", "line_avg_dev", "line_ratio"}, ...],
"command", "budget", "machine"}``; :func:`~plnet_plugin.experiments.runs.machine`), ``ablation_synthetic.md`` (Table 3's layout, mean and spread over seeds,
one block per protocol) and ``ablation_synthetic_points.png`` (predicted point clouds of rows b
and l beside the ground truth, when matplotlib is installed).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import torch

from plnet_plugin.experiments.budget import AblationBudget
from plnet_plugin.experiments.comparison_figures import attach_rays, point_cloud_figure
from plnet_plugin.experiments.rows import (
    DEFAULT_ROWS,
    PROTOCOLS,
    REFERENCE_ROW,
    ROW_LABELS,
    ROWS,
    ablation_table,
    has_priors,
    relative_change,
    result_rows,
    row_overrides,
)
from plnet_plugin.experiments.runs import (
    evaluate_checkpoint,
    evaluate_reference,
    machine,
    prepare_data,
    test_dataset,
    train_config,
    train_run,
)


def run_folder_name(row: str, seed: int, budget: AblationBudget) -> str:
    """The run folder of row ``row``, seed ``seed`` under ``budget``: ``ROW_seedS``, then a tag for
    each variant setting that differs from :class:`AblationBudget`'s default and changes this row's
    run, so that variants trained in one WORK keep their own runs:

    - ``_planar-disparity`` for ``planar_param="disparity"``, ``_planar-bounds`` for
      ``planar_bounds`` and ``_planar-initD`` for ``planar_init_depth=D``, on the planar rows;
    - ``_priors-xS`` for ``prior_scale=S``, on the rows with priors;
    - ``_hold-contrast`` for ``hold_depth_contrast`` and ``_keep-spread`` for
      ``keep_depth_spread``, on the rows with L_pc or L_lc;
    - ``_sides-split`` for ``line_sides="split"``, on the rows with L_lc;
    - ``_lr-decayE`` for ``lr_decay_epochs=(E,)`` (``E1-E2`` for several), on every row;
    - ``_motion_R`` for ``motion_row=R``, on every row.

    Example:
        >>> budget = AblationBudget(planar_param="disparity", prior_scale=0.25)
        >>> run_folder_name("l", 0, budget), run_folder_name("e", 1, budget), run_folder_name("b", 2, budget)
        ('l_seed0_planar-disparity_priors-x0.25', 'e_seed1_planar-disparity', 'b_seed2')
    """
    default = AblationBudget()
    tags = []
    if ROWS[row]["head"] == "planar":
        if budget.planar_param != default.planar_param:
            tags.append(f"planar-{budget.planar_param}")
        if budget.planar_bounds != default.planar_bounds:
            tags.append("planar-bounds" if budget.planar_bounds else "planar-no-bounds")
        if budget.planar_init_depth != default.planar_init_depth:
            tags.append(f"planar-init{budget.planar_init_depth:g}")
    if has_priors(row) and budget.prior_scale != default.prior_scale:
        tags.append(f"priors-x{budget.prior_scale:g}")
    if budget.hold_depth_contrast and (ROWS[row]["w_pc"] or ROWS[row]["w_lc"]):
        tags.append("hold-contrast")
    if budget.keep_depth_spread and (ROWS[row]["w_pc"] or ROWS[row]["w_lc"]):
        tags.append("keep-spread")
    if budget.line_sides != default.line_sides and ROWS[row]["w_lc"]:
        tags.append(f"sides-{budget.line_sides}")
    if budget.lr_decay_epochs:
        tags.append("lr-decay" + "-".join(str(e) for e in budget.lr_decay_epochs))
    if budget.motion_row is not None:
        tags.append(f"motion_{budget.motion_row}")
    return "_".join((f"{row}_seed{seed}", *tags))


def row_config(row: str, seed: int, budget: AblationBudget, data: Path, out: Path, progress: bool = True,
               motion_from: Path | None = None):
    """The resolved TrainConfig of Table 3 row ``row`` trained with ``seed`` under ``budget``
    (its ``prior_warmup``, ``prior_scale`` and ``plugins`` included), run folder ``out``, warped
    with the motion of the frozen run ``motion_from`` where one is given."""
    overrides = {**row_overrides(row, budget.prior_scale),
                 **({} if motion_from is None else {"motion_from": str(motion_from)})}
    return train_config(overrides, seed, budget, data, out, progress, prior_warmup=budget.prior_warmup,
                        plugins=budget.plugins)


def motion_reference_run(budget: AblationBudget, seed: int, data: Path, work: Path, progress: bool = True) -> Path:
    """The weights of ``budget.motion_row``'s run of ``seed`` (its own motion, kept with its pose
    network), trained first where WORK lacks it."""
    row, own = budget.motion_row, dataclasses.replace(budget, motion_row=None)
    config = row_config(row, seed, own, data, work / "runs" / run_folder_name(row, seed, own), progress)
    return train_run(config, keep_pose=True)


def run_ablation(budget: AblationBudget, out: Path, work: Path, rows: tuple[str, ...] = DEFAULT_ROWS,
                 progress: bool = True, command: str = "", note: str = "",
                 name: str = "ablation_synthetic") -> dict:
    """Train and evaluate every (row, seed); write the JSON, the Markdown table and the figure.

    Runs whose folder already holds a finished run of the same config are evaluated, not
    retrained (:func:`~plnet_plugin.experiments.runs.train_run`). ``command`` is the command line
    that ran the ablation, recorded with the results; ``note`` is stored in the JSON and printed
    under the Markdown title (e.g. to label a smoke run).
    """
    unknown = [r for r in rows if r not in ROWS]
    if unknown:
        raise ValueError(f"rows must be among {list(ROWS)}, got {unknown}")
    tic = time.perf_counter()
    data = prepare_data(work / "data", budget, progress)
    results: list[dict] = []
    examples: dict[str, dict] = {}
    seconds: dict[str, float] = {}
    first_K = test_dataset(data, budget)[0]["K"]
    reference = evaluate_reference(data, budget, progress, prior_cache=work / "pseudo_labels",
                                   max_images=budget.test_images)
    results.extend(result_rows(reference, row=REFERENCE_ROW, seed=None))
    for seed in budget.seeds:
        motion_from = None if budget.motion_row is None else motion_reference_run(budget, seed, data, work, progress)
        for row in rows:
            start = time.perf_counter()
            config = row_config(row, seed, budget, data, work / "runs" / run_folder_name(row, seed, budget), progress,
                                motion_from)
            checkpoint = train_run(config)
            evaluation = evaluate_checkpoint(checkpoint, data, budget, progress, examples=1,
                                             prior_cache=work / "pseudo_labels", max_images=budget.test_images)
            results.extend(result_rows(evaluation, row=row, seed=seed))
            if seed == budget.seeds[0] and row in ("b", "l"):
                examples[f"({row}) {ROW_LABELS[row]}"] = attach_rays(evaluation["examples"][0], first_K)
            seconds[f"{row}_seed{seed}"] = time.perf_counter() - start
    report = {
        "rows": results,
        "command": command,
        "budget": dataclasses.asdict(budget),
        "machine": machine(),
        "note": note,
        "relative_change_l_vs_b": {p: relative_change(results, p) for p in PROTOCOLS},
        "relative_change_b_vs_const": {p: relative_change(results, p, base=REFERENCE_ROW, other="b") for p in PROTOCOLS},
        "seconds": {"total": time.perf_counter() - tic, **seconds},
        "torch_threads": torch.get_num_threads(),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(report, indent=2) + "\n")
    markdown = [f"# Table 3 ablation on the synthetic benchmark\n\n{note}\n\nCommand: `{command}`\n",
                "Budget: " + ", ".join(f"{k}={v}" for k, v in report["budget"].items()) + "\n"]
    for protocol in PROTOCOLS:
        markdown.append(f"## {protocol} instances\n\n{ablation_table(results, protocol)}\n")
        change = report["relative_change_l_vs_b"][protocol]
        markdown.append("(l) vs (b): " + ", ".join(f"{k} {v:+.1%}" for k, v in change.items()) + "\n")
    (out / f"{name}.md").write_text("\n".join(markdown))
    if len(examples) == 2:
        point_cloud_figure(examples, out / f"{name}_points.png")
    return report
