"""Readable evaluation output: Markdown tables in the paper's layout beside its published rows.

The published rows are the PLNet paper's (Jiang et al., 3DV 2021): Tab. 1 (NYU Depth V2 depth,
654 test images, median scaling), Tab. 2 (NYU flatness / straightness on reliable pseudo planes
and lines) and Tab. 4 (ScanNet transfer). They are shown only beside results of the same protocol
and are always labelled "published".

The figures of an evaluation (:func:`depth_figure`, :func:`structure_figure`) live in
:mod:`plnet_plugin.evaluation.figures`.
"""

from __future__ import annotations

import math
from pathlib import Path

__all__ = [
    "PUBLISHED_NYU_DEPTH",
    "PUBLISHED_NYU_STRUCTURE",
    "PUBLISHED_SCANNET_DEPTH",
    "markdown_report",
    "pose_report",
]

#: PLNet Tab. 1, unsupervised block and the supervised DepthNet: rel, log10, rms, d1, d2, d3
PUBLISHED_NYU_DEPTH: dict[str, tuple[float, ...]] = {
    "MovingIndoor": (0.208, 0.086, 0.712, 0.674, 0.900, 0.968),
    "TrainFlow": (0.189, 0.079, 0.686, 0.701, 0.912, 0.978),
    "Monodepth2": (0.171, 0.071, 0.639, 0.750, 0.945, 0.987),
    "P²Net (3 frames)": (0.159, 0.068, 0.599, 0.772, 0.942, 0.984),
    "P²Net (5 frames)": (0.150, 0.064, 0.561, 0.796, 0.948, 0.986),
    "PLNet (3 frames)": (0.151, 0.064, 0.562, 0.790, 0.953, 0.989),
    "PLNet (5 frames)": (0.144, 0.061, 0.540, 0.807, 0.957, 0.990),
    "DepthNet (supervised)": (0.136, 0.058, 0.492, 0.828, 0.963, 0.990),
}
#: PLNet Tab. 2: plane Avg Dev, Max Dev, R_plane, line Avg Dev, Max Dev, R_line (metres / ratios)
PUBLISHED_NYU_STRUCTURE: dict[str, tuple[float, ...]] = {
    "Monodepth2": (0.0387, 0.1479, 0.0248, 0.0344, 0.1124, 0.0428),
    "TrainFlow": (0.0290, 0.1007, 0.0146, 0.0256, 0.0757, 0.0221),
    "P²Net (3 frames)": (0.0191, 0.1010, 0.0127, 0.0165, 0.0586, 0.0170),
    "P²Net (5 frames)": (0.0224, 0.1063, 0.0148, 0.0172, 0.0602, 0.0171),
    "PLNet (3 frames)": (0.0163, 0.1027, 0.0123, 0.0117, 0.0459, 0.0118),
    "PLNet (5 frames)": (0.0198, 0.1154, 0.0153, 0.0147, 0.0591, 0.0158),
    "Supervised DepthNet": (0.0252, 0.1362, 0.0194, 0.0257, 0.0863, 0.0367),
    "Kinect depth": (0.0194, 0.1170, 0.0173, 0.0234, 0.0808, 0.0373),
}
#: PLNet Tab. 4 (trained on NYU, tested on ScanNet): rel, rms, log10, d1
PUBLISHED_SCANNET_DEPTH: dict[str, tuple[float, ...]] = {
    "MovingIndoor": (0.212, 0.483, 0.088, 0.650),
    "TrainFlow": (0.195, 0.458, 0.083, 0.684),
    "Monodepth2": (0.191, 0.444, 0.080, 0.692),
    "P²Net (3 frames)": (0.178, 0.425, 0.075, 0.729),
    "P²Net (5 frames)": (0.175, 0.420, 0.074, 0.740),
    "PLNet (3 frames)": (0.176, 0.414, 0.074, 0.735),
    "PLNet (5 frames)": (0.168, 0.404, 0.072, 0.750),
    "Supervised DepthNet": (0.171, 0.420, 0.073, 0.740),
}

_NYU_DEPTH_COLUMNS = (("rel", "abs_rel"), ("log10", "log10"), ("rms", "rmse"), ("δ<1.25", "a1"), ("δ<1.25²", "a2"), ("δ<1.25³", "a3"))
_SCANNET_COLUMNS = (("rel", "abs_rel"), ("rms", "rmse"), ("log10", "log10"), ("δ<1.25", "a1"))
_STRUCTURE_COLUMNS = ("Avg Dev", "Max Dev", "R_plane", "Avg Dev", "Max Dev", "R_line")


def _cell(value: float, digits: int) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def _structure_values(results: dict, labels: str) -> tuple[float, ...] | None:
    flat = results.get("flatness", {}).get(labels)
    straight = results.get("straightness", {}).get(labels)
    if flat is None or straight is None:
        return None
    return tuple(flat[k] for k in ("avg_dev", "max_dev", "ratio")) + tuple(straight[k] for k in ("avg_dev", "max_dev", "ratio"))


def _gt_structure_values(results: dict, labels: str) -> tuple[float, ...] | None:
    flat = results.get("flatness", {}).get(labels)
    straight = results.get("straightness", {}).get(labels)
    if flat is None or straight is None:
        return None
    keys = ("gt_avg_dev", "gt_max_dev", "gt_ratio")
    return tuple(flat[k] for k in keys) + tuple(straight[k] for k in keys)


def markdown_report(results: dict, name: str = "ours") -> str:
    """The evaluation as Markdown: depth table, flatness/straightness table, counts.

    Args:
        results: output of :func:`plnet_plugin.evaluation.loop.evaluate_model`.
        name: label of our row (e.g. the checkpoint's run name).

    Returns:
        Markdown text. For the ``nyu`` protocol our rows stand above the paper's published rows
        (Tab. 1 and Tab. 2 layout); for ``scannet`` above Tab. 4; other protocols (synthetic,
        ``nyu-p2net``) show our rows only, since nothing comparable was published.
    """
    protocol = results["protocol"]
    depth = results["depth"]
    out = [f"# Evaluation: {name}", "",
           f"Protocol `{protocol}`, {depth['num_images']} images, depth range {results['min_depth']}–"
           f"{results['max_depth']} m, {'per-image median scaling' if results['median_scaling'] else 'no scaling'}"
           f" (median scale ratio {_cell(depth['scale_ratio_median'], 3)}, std {_cell(depth['scale_ratio_std'], 3)}).", ""]
    columns = _SCANNET_COLUMNS if protocol == "scannet" else _NYU_DEPTH_COLUMNS
    rows = [[f"**{name}**"] + [_cell(depth[key], 3) for _, key in columns]]
    published = {"nyu": (PUBLISHED_NYU_DEPTH, "Tab. 1"), "scannet": (PUBLISHED_SCANNET_DEPTH, "Tab. 4")}.get(protocol)
    if published is not None:
        table, where = published
        rows += [[f"{method} (published, PLNet {where})"] + [_cell(v, 3) for v in values] for method, values in table.items()]
    out += ["## Depth", "", _table(["method"] + [c for c, _ in columns], rows), ""]
    label_sets = [labels for labels in ("pseudo", "exact") if _structure_values(results, labels) is not None]
    if label_sets:
        rows = []
        for labels in label_sets:
            rows.append([f"**{name}** ({labels} instances)"] + [_cell(v, 4) for v in _structure_values(results, labels)])
            rows.append([f"ground-truth depth ({labels} instances)"] + [_cell(v, 4) for v in _gt_structure_values(results, labels)])
        if protocol == "nyu":
            rows += [[f"{method} (published, PLNet Tab. 2)"] + [_cell(v, 4) for v in values]
                     for method, values in PUBLISHED_NYU_STRUCTURE.items()]
        header = ["method"] + [f"plane {c}" if i < 3 else f"line {c}" for i, c in enumerate(_STRUCTURE_COLUMNS)]
        out += ["## Flatness and straightness", "",
                "Deviations in metres on instances whose ground-truth max deviation is below "
                f"{results['max_gt_deviation']} m. *pseudo*: superpixels and LSD lines of the test image (the "
                "paper's protocol); *exact*: the generator's ground-truth planes and lines (synthetic only).", "",
                _table(header, rows), ""]
        counts = []
        for labels in label_sets:
            for kind, key in (("planes", "flatness"), ("lines", "straightness")):
                m = results[key][labels]
                counts.append([f"{labels} {kind}", str(m["num_instances"]), str(m["num_reliable"]),
                               _cell(m["reliable_fraction"], 3), _cell(m["gt_avg_dev_all"], 4)])
        out += [_table(["instances", "total", "reliable", "fraction", "GT Avg Dev before selection"], counts), ""]
    if results.get("figures"):
        out += ["## Figures", ""] + [f"![{Path(f).stem}]({f})" for f in results["figures"]] + [""]
    return "\n".join(out)


def pose_report(results: dict) -> str:
    """The Markdown table of a pose evaluation: mean and median rotation, translation direction and
    translation errors (``results`` of :func:`plnet_plugin.evaluation.pose.evaluate_pose`)."""
    table = ["# Pose evaluation", "", f"{results['num_pairs']} pairs; translation in cm after the least-squares "
             "scale on the prediction.", "", "| | rot (deg) | t dir (deg) | t (cm) |", "|---|---|---|---|"]
    for stat in ("mean", "median"):
        table.append(f"| {stat} | " + " | ".join(f"{results[f'{stat}_{k}']:.3f}" for k in ("rot_deg", "t_deg", "t_cm")) + " |")
    return "\n".join(table)
