"""The rows of the paper's Table 3 as training configurations, and the table of their results.

Each row that matters is a set of :class:`~plnet_plugin.baseline.config.TrainConfig` overrides on
top of ``method="plnet"`` (:data:`ROWS`). All rows use PLNet's photometric loss (mean SSIM + L1
per source frame, summed over the sources), so they differ only in the head and the prior terms:

====  ===========================================  ==========================================
row   Table 3                                      TrainConfig
====  ===========================================  ==========================================
b     L_pe + L_ds (disparity output)               head disparity, L_ds 0.001
c     L_pe + L_ds + L_pc (disparity)               + w_pc 2.0
d     L_pe + L_ds + L_pc + L_lc (disparity)        + w_pc 2.0, w_lc 0.5
e     L_pe (planar coefficients)                   head planar, no smoothness
f     L_pe + L_cos                                 head planar, L_cos 0.2
h     L_pe + L_cos + L_pc                          + w_pc 2.0
j     L_pe + L_cos + L_lc                          + w_lc 0.5
l     L_pe + L_cos + L_pc + L_lc (PLNet)           + w_pc 2.0, w_lc 0.5
====  ===========================================  ==========================================

A reference row ``const``, a constant depth map, is evaluated beside the trained rows.
``plnet ablate`` without ``--rows`` runs :data:`DEFAULT_ROWS`, every row but (c), which is chosen
by name (``--rows c``) so that the ablations recorded without ``--rows`` still train what they did.
:func:`row_overrides` scales PLNet's prior weights of a row (``--prior-scale``).
"""

from __future__ import annotations

import math

import numpy as np

#: Table 3 rows -> TrainConfig overrides (the rest comes from ``method="plnet"`` and the budget)
ROWS: dict[str, dict] = {
    "b": {"head": "disparity", "smoothness": "disparity", "w_smooth": 0.001, "w_pc": 0.0, "w_lc": 0.0},
    "c": {"head": "disparity", "smoothness": "disparity", "w_smooth": 0.001, "w_pc": 2.0, "w_lc": 0.0},
    "d": {"head": "disparity", "smoothness": "disparity", "w_smooth": 0.001, "w_pc": 2.0, "w_lc": 0.5},
    "e": {"head": "planar", "smoothness": "none", "w_smooth": 0.0, "w_pc": 0.0, "w_lc": 0.0},
    "f": {"head": "planar", "smoothness": "planar", "w_smooth": 0.2, "w_pc": 0.0, "w_lc": 0.0},
    "h": {"head": "planar", "smoothness": "planar", "w_smooth": 0.2, "w_pc": 2.0, "w_lc": 0.0},
    "j": {"head": "planar", "smoothness": "planar", "w_smooth": 0.2, "w_pc": 0.0, "w_lc": 0.5},
    "l": {"head": "planar", "smoothness": "planar", "w_smooth": 0.2, "w_pc": 2.0, "w_lc": 0.5},
}

#: the rows ``plnet ablate`` and :func:`~plnet_plugin.experiments.ablation.run_ablation` run by default
DEFAULT_ROWS: tuple[str, ...] = ("b", "d", "e", "f", "h", "j", "l")

#: the override keys of PLNet's prior weights that ``prior_scale`` multiplies (``w_smooth`` only
#: where it weighs L_cos, ``smoothness="planar"``; L_ds of the disparity rows is the baseline's own)
PRIOR_WEIGHTS = ("w_pc", "w_lc")


def row_overrides(row: str, prior_scale: float = 1.0) -> dict:
    """``ROWS[row]`` with the weights of PLNet's priors (L_cos on the planar head, L_pc, L_lc) times
    ``prior_scale``; the photometric loss and (b)/(d)'s L_ds keep their weights.

    Example:
        >>> row_overrides("l", 0.25)["w_smooth"], row_overrides("l", 0.25)["w_pc"], row_overrides("d", 0.5)["w_smooth"]
        (0.05, 0.5, 0.001)
    """
    overrides = dict(ROWS[row])
    scaled = (*PRIOR_WEIGHTS, "w_smooth") if overrides["smoothness"] == "planar" else PRIOR_WEIGHTS
    for key in scaled:
        overrides[key] = overrides[key] * prior_scale
    return overrides


def has_priors(row: str) -> bool:
    """Whether Table 3 row ``row`` has any of PLNet's prior terms (L_cos, L_pc or L_lc)."""
    overrides = ROWS[row]
    return bool(overrides["w_pc"] or overrides["w_lc"] or (overrides["smoothness"] == "planar" and overrides["w_smooth"]))


#: Table 3's "Methods" column
ROW_LABELS: dict[str, str] = {
    "b": "L_pe + L_ds",
    "c": "L_pe + L_ds + L_pc",
    "d": "L_pe + L_ds + L_pc + L_lc",
    "e": "L_pe",
    "f": "L_pe + L_cos",
    "h": "L_pe + L_cos + L_pc",
    "j": "L_pe + L_cos + L_lc",
    "l": "L_pe + L_cos + L_pc + L_lc",
}

#: the untrained reference row (:class:`~plnet_plugin.experiments.runs.ConstantDepth`), evaluated once, ``seed`` None
REFERENCE_ROW = "const"
ROW_LABELS[REFERENCE_ROW] = "constant depth (untrained reference)"

PROTOCOLS = ("pseudo", "exact")
#: metric columns of a result row, in Table 3's order
METRICS = ("abs_rel", "rmse", "a1", "plane_avg_dev", "plane_ratio", "line_avg_dev", "line_ratio")
HEADERS = ("rel", "rms", "δ<1.25", "plane Avg Dev", "R_plane", "line Avg Dev", "R_line")


def result_rows(results: dict, **keys) -> list[dict]:
    """One flat row per protocol (``pseudo``, ``exact``) of an ``evaluate_model`` result."""
    depth = results["depth"]
    rows = []
    for protocol in PROTOCOLS:
        flat, straight = results["flatness"][protocol], results["straightness"][protocol]
        rows.append({**keys, "protocol": protocol, "abs_rel": depth["abs_rel"], "rmse": depth["rmse"],
                     "a1": depth["a1"], "plane_avg_dev": flat["avg_dev"], "plane_ratio": flat["ratio"],
                     "line_avg_dev": straight["avg_dev"], "line_ratio": straight["ratio"],
                     "plane_reliable": flat["num_reliable"], "line_reliable": straight["num_reliable"]})
    return rows


def _mean_spread(values: list[float]) -> tuple[float, float]:
    array = np.asarray(values, dtype=np.float64)
    return float(array.mean()), float(array.std()) if len(array) > 1 else float("nan")


def ablation_table(rows: list[dict], protocol: str, labels: dict[str, str] | None = None) -> str:
    """Table 3's layout for one protocol: mean over seeds (± population std when >1 seed).

    ``labels`` ({row id: label}, in table order) names the rows; default the reference row and
    Table 3's rows with :data:`ROW_LABELS`."""
    labels = labels or {row: ROW_LABELS[row] for row in (REFERENCE_ROW, *ROWS)}
    lines = ["| ID | Methods | seeds | " + " | ".join(HEADERS) + " |", "|---" * (len(HEADERS) + 3) + "|"]
    for row, label in labels.items():
        chosen = [r for r in rows if r["row"] == row and r["protocol"] == protocol]
        if not chosen:
            continue
        cells = []
        for metric in METRICS:
            mean, spread = _mean_spread([r[metric] for r in chosen])
            cells.append(f"{mean:.4f}" + (f" ± {spread:.4f}" if math.isfinite(spread) else ""))
        seeds = "-" if row == REFERENCE_ROW else str(len(chosen))
        lines.append(f"| ({row}) | {label} | {seeds} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def relative_change(rows: list[dict], protocol: str, base: str = "b", other: str = "l") -> dict[str, float]:
    """(other - base) / base of the seed means of each metric (negative = lower)."""
    out = {}
    for metric in METRICS:
        values = {key: [r[metric] for r in rows if r["row"] == key and r["protocol"] == protocol] for key in (base, other)}
        if values[base] and values[other]:
            a, b = np.mean(values[base]), np.mean(values[other])
            out[metric] = float((b - a) / a) if a else float("nan")
    return out
