"""Writing an evaluation to disk: ``metrics.json``, the per-image (per-pair) CSV, figures and ``report.md``."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from plnet_plugin.evaluation.protocol import LABEL_SOURCES


def json_ready(value):
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_evaluation(results: dict, out: str | Path, name: str = "ours", extra: dict | None = None) -> dict[str, Path]:
    """Write ``metrics.json``, ``per_image.csv``, figures and ``report.md`` to ``out``.

    Args:
        results: output of :func:`evaluate_model`.
        out: output folder (created).
        name: label of our rows in the report.
        extra: more entries for ``metrics.json`` (e.g. the checkpoint path).

    Returns:
        name -> path of every file written.
    """
    from plnet_plugin.evaluation.figures import depth_figure, structure_figure, write_png
    from plnet_plugin.evaluation.report import markdown_report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    figures = []
    for example in results.get("examples", []):
        stem = example["name"].replace("/", "_")
        figure = depth_figure(example["rgb"], example["pred"], example["gt"], example["valid"])
        figures.append(write_png(out / "figures" / f"{stem}_depth.png", figure).relative_to(out).as_posix())
        for labels in LABEL_SOURCES:
            if f"plane_dev_{labels}" in example:
                figure = structure_figure(example["rgb"], example[f"plane_dev_{labels}"], example[f"line_dev_{labels}"])
                path = write_png(out / "figures" / f"{stem}_structure_{labels}.png", figure)
                figures.append(path.relative_to(out).as_posix())
    summary = {k: v for k, v in results.items() if k not in ("per_image", "examples")}
    summary["figures"] = figures
    summary.update(extra or {})
    written["metrics"] = out / "metrics.json"
    written["metrics"].write_text(json.dumps(json_ready(summary), indent=2) + "\n")
    rows = results["per_image"]
    written["per_image"] = out / "per_image.csv"
    with written["per_image"].open("w", newline="") as handle:
        fields = list(dict.fromkeys(key for row in rows for key in row))
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    written["report"] = out / "report.md"
    written["report"].write_text(markdown_report({**results, "figures": figures}, name) + "\n")
    for figure in figures:
        written[figure] = out / figure
    return written


def write_pose_evaluation(results: dict, out: str | Path, extra: dict | None = None) -> dict[str, Path]:
    """Write ``metrics.json`` (the means and medians), ``per_pair.csv`` and ``report.md`` of a pose evaluation.

    Args:
        results: output of :func:`plnet_plugin.evaluation.pose.evaluate_pose`.
        out: output folder (created).
        extra: more entries for ``metrics.json`` (e.g. the checkpoint path).

    Returns:
        name -> path of every file written.
    """
    import torch

    from plnet_plugin.evaluation.report import pose_report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = {"metrics": out / "metrics.json", "per_pair": out / "per_pair.csv", "report": out / "report.md"}
    summary = {k: v for k, v in results.items() if not isinstance(v, (torch.Tensor, list))}
    summary.update(extra or {})
    written["metrics"].write_text(json.dumps(json_ready(summary), indent=2) + "\n")
    with written["per_pair"].open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["name", "rot_deg", "t_deg", "t_cm"])
        writer.writeheader()
        writer.writerows(results["per_pair"])
    written["report"].write_text(pose_report(results) + "\n")
    return written
