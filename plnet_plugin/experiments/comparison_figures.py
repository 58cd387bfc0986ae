"""Figures that compare the runs of an experiment: predicted point clouds beside the ground truth,
and the demo's strips.

The point clouds need matplotlib (the ``plots`` extra); without it :func:`point_cloud_figure`
returns None. The depth and deviation strips are drawn with OpenCV
(:mod:`plnet_plugin.evaluation.figures`).
"""

from __future__ import annotations

from pathlib import Path

import torch


def attach_rays(example: dict, K: torch.Tensor) -> dict:
    """Add ``rays`` (3, H, W) numpy at the example's resolution from intrinsics ``K`` (3, 3)."""
    from plnet_plugin.geometry import pixel_rays

    height, width = example["gt"].shape
    example["rays"] = pixel_rays(K.double()[None], height, width)[0].numpy()
    return example


#: the two views of :func:`point_cloud_figure`: (horizontal axis, vertical axis, their names) per row
VIEWS = ((0, 2, ("x", "z")), (2, 1, ("z", "y")))
VIEW_LABELS = ("top view (x-z, from above)", "side view (z-y, from the right)")


def point_cloud_figure(examples: dict[str, dict], path: Path) -> Path | None:
    """Top-down (x-z) and side (z-y) views of one test image's points: ground truth and each run.

    Args:
        examples: ``{title: evaluate_model example}`` (``pred`` median-scaled, ``gt``, ``valid``,
            ``rgb``) with ``rays`` (:func:`attach_rays`).
    Returns:
        The PNG path, or None without matplotlib.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    first = next(iter(examples.values()))
    rays = first["rays"]
    clouds = {"ground truth": first["gt"], **{title: ex["pred"] for title, ex in examples.items()}}
    valid = first["valid"]
    colour = first["rgb"][valid].reshape(-1, 3) / 255.0
    fig, axes = plt.subplots(2, len(clouds), figsize=(3.2 * len(clouds), 6), squeeze=False)
    for column, (title, depth) in enumerate(clouds.items()):
        points = (rays * depth[None])[:, valid]
        for row, (i, j, names) in enumerate(VIEWS):
            ax = axes[row, column]
            ax.scatter(points[i], points[j], c=colour, s=1.5, linewidths=0)
            ax.set_xlabel(f"{names[0]} (m)")
            ax.set_ylabel(f"{names[1]} (m)")
            if row == 1:
                ax.invert_yaxis()
            ax.set_aspect("equal", adjustable="datalim")
        axes[0, column].set_title(title, fontsize=10)
    for row, label in enumerate(VIEW_LABELS):
        fig.text(0.005, 1 - (row + 0.5) / len(VIEWS), label, rotation=90, va="center", ha="left", fontsize=10)
    fig.suptitle(f"predicted point clouds (median-scaled), test image {first['name']}", fontsize=10)
    fig.tight_layout(rect=(0.025, 0, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def demo_figures(examples: dict[str, list[dict]], folder: Path) -> list[Path]:
    """``demo_depth.png``, ``demo_structure.png`` and ``demo_points.png`` in ``folder``.

    Args:
        examples: ``{method: [evaluate_model example with rays, ...]}``; per kept test image,
            one row per method, in the dict's order, labelled on the left with the method and the
            image (depth: RGB | depth | ground truth | error; structure: plane / line deviation
            maps on the exact instances; :mod:`plnet_plugin.evaluation.figures`).

    Returns:
        The paths written (the point clouds only with matplotlib).
    """
    from plnet_plugin.evaluation.figures import depth_figure, labelled_rows, structure_figure, write_png

    depth_rows, structure_rows, labels = [], [], []
    for i in range(min(len(v) for v in examples.values())):
        for name, kept in examples.items():
            ex = kept[i]
            depth_rows.append(depth_figure(ex["rgb"], ex["pred"], ex["gt"], ex["valid"]))
            structure_rows.append(structure_figure(ex["rgb"], ex["plane_dev_exact"], ex["line_dev_exact"]))
            scene, _, frame = ex["name"].rpartition("_")
            labels.append([name, scene, f"frame {frame}"] if scene else [name, ex["name"]])
    written = [write_png(folder / "demo_depth.png", labelled_rows(depth_rows, labels)),
               write_png(folder / "demo_structure.png", labelled_rows(structure_rows, labels))]
    points = point_cloud_figure({name: kept[0] for name, kept in examples.items()}, folder / "demo_points.png")
    return written + ([points] if points is not None else [])
