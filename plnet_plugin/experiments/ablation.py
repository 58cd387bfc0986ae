"""``plnet ablate``: the paper's Table 3 ablation on the synthetic benchmark.

Each row of Table 3 that matters is a set of :class:`~plnet_plugin.baseline.config.TrainConfig`
overrides (:data:`ROWS`); every row is trained with the same :class:`AblationBudget` (steps,
resolution, batch, seeds, data) on the synthetic train split and evaluated with
:func:`plnet_plugin.evaluation.evaluate.evaluate_model` on the held-out test split under the
``synthetic`` protocol, which scores flatness and straightness on two instance sources: the
paper's *pseudo* instances (superpixels and LSD lines of each test image) and the *exact*
ground-truth planes and segments. All rows use PLNet's photometric loss (mean SSIM + L1 per
source frame, summed over the sources), so they differ only in the head and the prior terms:

====  ===========================================  ==========================================
row   Table 3                                      TrainConfig
====  ===========================================  ==========================================
b     L_pe + L_ds (disparity output)               head disparity, L_ds 0.001
d     L_pe + L_ds + L_pc + L_lc (disparity)        + w_pc 2.0, w_lc 0.5
e     L_pe (planar coefficients)                   head planar, no smoothness
f     L_pe + L_cos                                 head planar, L_cos 0.2
h     L_pe + L_cos + L_pc                          + w_pc 2.0
j     L_pe + L_cos + L_lc                          + w_lc 0.5
l     L_pe + L_cos + L_pc + L_lc (PLNet)           + w_pc 2.0, w_lc 0.5
====  ===========================================  ==========================================

Outputs (in ``--out``, default ``benchmarks/results``): ``ablation_synthetic.json``
(``{"rows": [{"row", "seed", "protocol", "abs_rel", "rmse", "a1", "plane_avg_dev",
"plane_ratio", "line_avg_dev", "line_ratio"}, ...], "command", "budget"}``),
``ablation_synthetic.md`` (Table 3's layout, mean and spread over seeds, one block per protocol)
and ``ablation_synthetic_points.png`` (predicted point clouds of rows b and l beside the ground
truth, when matplotlib is installed). Example::

    plnet ablate --pose gt --disparity-range 0.5 20 --prior-warmup 400 --steps 800 --seeds 0 1 2 3
    plnet ablate --steps 800 --seeds 0 1 --out /tmp/ablation_pose_net    # the paper's pose network and schedule

The committed run is the first. docs/experiments.md explains the control ``--pose gt`` and the
warm-up of L_pc and L_lc (``--prior-warmup``). A reference row ``const``, a constant depth map,
is evaluated beside the trained rows.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from plnet_plugin.baseline.config import POSE_SOURCES

#: Table 3 rows -> TrainConfig overrides (the rest comes from ``method="plnet"`` and the budget)
ROWS: dict[str, dict] = {
    "b": {"head": "disparity", "smoothness": "disparity", "w_smooth": 0.001, "w_pc": 0.0, "w_lc": 0.0},
    "d": {"head": "disparity", "smoothness": "disparity", "w_smooth": 0.001, "w_pc": 2.0, "w_lc": 0.5},
    "e": {"head": "planar", "smoothness": "none", "w_smooth": 0.0, "w_pc": 0.0, "w_lc": 0.0},
    "f": {"head": "planar", "smoothness": "planar", "w_smooth": 0.2, "w_pc": 0.0, "w_lc": 0.0},
    "h": {"head": "planar", "smoothness": "planar", "w_smooth": 0.2, "w_pc": 2.0, "w_lc": 0.0},
    "j": {"head": "planar", "smoothness": "planar", "w_smooth": 0.2, "w_pc": 0.0, "w_lc": 0.5},
    "l": {"head": "planar", "smoothness": "planar", "w_smooth": 0.2, "w_pc": 2.0, "w_lc": 0.5},
}

#: Table 3's "Methods" column
ROW_LABELS: dict[str, str] = {
    "b": "L_pe + L_ds",
    "d": "L_pe + L_ds + L_pc + L_lc",
    "e": "L_pe",
    "f": "L_pe + L_cos",
    "h": "L_pe + L_cos + L_pc",
    "j": "L_pe + L_cos + L_lc",
    "l": "L_pe + L_cos + L_pc + L_lc",
}

#: the untrained reference row (:class:`ConstantDepth`), evaluated once, ``seed`` None
REFERENCE_ROW = "const"
ROW_LABELS[REFERENCE_ROW] = "constant depth (untrained reference)"

PROTOCOLS = ("pseudo", "exact")
#: TrainConfig fields that do not change what a run computes (ignored when reusing a finished run)
DISPLAY_FIELDS = ("progress", "log_every", "tensorboard")
#: metric columns of a result row, in Table 3's order
METRICS = ("abs_rel", "rmse", "a1", "plane_avg_dev", "plane_ratio", "line_avg_dev", "line_ratio")
HEADERS = ("rel", "rms", "δ<1.25", "plane Avg Dev", "R_plane", "line Avg Dev", "R_line")


@dataclass
class AblationBudget:
    """The fixed budget every row is trained with (defaults: the full run on 2 CPU cores).

    Attributes:
        steps: optimiser steps per run.
        height, width: training and evaluation resolution (multiples of 32).
        batch_size: images per step.
        lr: Adam learning rate (the paper's 1e-4).
        seeds: training seeds; every row runs once per seed.
        train_scenes, train_frames: synthetic train split (scenes x frames per scene).
        test_scenes, test_frames: synthetic test split (disjoint rooms). 32 rooms x 10 frames: one
            run's AbsRel ranges from 0.07 to 0.37 between rooms, and 4 rooms x 20 frames ranked
            the heads differently from other held-out rooms (docs/experiments.md, 3.7).
        test_images: evaluate on the first N test frames (None = all).
        frame_step: k, source frames at t - k and t + k (None: the synthetic preset, 5).
        pose: ``"net"`` (the pose network, the paper's setting) or ``"gt"`` (the rendered camera
            motion: a control that isolates what the depth terms do, see docs/experiments.md).
        disparity_range: (min, max) depth of the sigmoid disparity head of rows (b) and (d)
            (Monodepth2's 0.1-10 m by default). With ``pose="gt"`` depth is metric and that range
            starts the head at 0.19 m, 15x nearer than the rooms, where a seed can slide into the
            sigmoid's flat far end (depth = max everywhere); 0.5-20 m starts it at 1 m.
        data_seed: base seed of the rendered rooms.
        device: ``cpu``, ``cuda`` or ``auto``.
        prior_warmup: ``TrainConfig.prior_warmup`` of the rows with L_pc or L_lc (0 = the paper:
            the consistency terms are on from the first step); the other rows are unaffected.
        plugins: extra plugin modules registered in every run (``TrainConfig.plugins``), e.g.
            ``gt_prior_labels`` from ``examples/`` (with ``PYTHONPATH=examples``) to give L_pc and
            L_lc the exact labels instead of pseudo labels. They must stay importable to evaluate.
    """

    steps: int = 800
    height: int = 96
    width: int = 128
    batch_size: int = 4
    lr: float = 1e-4
    seeds: tuple[int, ...] = (0, 1)
    train_scenes: int = 8
    train_frames: int = 120
    test_scenes: int = 32
    test_frames: int = 10
    test_images: int | None = None
    frame_step: int | None = None
    pose: str = "net"
    disparity_range: tuple[float, float] = (0.1, 10.0)
    data_seed: int = 0
    device: str = "auto"
    prior_warmup: int = 0
    plugins: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "train_scenes", "train_frames", "test_scenes", "test_frames"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        for name in ("height", "width"):
            value = getattr(self, name)
            if value < 32 or value % 32:
                raise ValueError(f"{name} must be a positive multiple of 32, got {value!r}")
        if not self.seeds:
            raise ValueError("seeds must not be empty")
        if self.pose not in POSE_SOURCES:
            raise ValueError(f"pose must be one of {POSE_SOURCES}, got {self.pose!r}")
        if self.frame_step is not None and self.frame_step < 1:
            raise ValueError(f"frame_step must be >= 1, got {self.frame_step!r}")
        if self.prior_warmup < 0:
            raise ValueError(f"prior_warmup must be >= 0, got {self.prior_warmup!r}")
        if not self.lr > 0:
            raise ValueError(f"lr must be > 0, got {self.lr!r}")
        self.seeds = tuple(int(s) for s in self.seeds)
        low, high = (float(v) for v in self.disparity_range)
        if not 0 < low < high:
            raise ValueError(f"disparity_range must be 0 < min < max, got {self.disparity_range!r}")
        self.disparity_range = (low, high)
        self.plugins = tuple(str(p) for p in self.plugins)


def prepare_data(root: str | Path, budget: AblationBudget, progress: bool = True) -> Path:
    """Render the synthetic train and test splits into ``root`` (kept when already complete)."""
    from plnet_plugin.data.synthetic.writer import write_synthetic_dataset

    root = Path(root)
    for split, scenes, frames in (("train", budget.train_scenes, budget.train_frames),
                                  ("test", budget.test_scenes, budget.test_frames)):
        write_synthetic_dataset(root, split, scenes=scenes, frames=frames, height=budget.height, width=budget.width,
                                seed=budget.data_seed, progress=progress)
    return root


def train_config(overrides: dict, seed: int, budget: AblationBudget, data: Path, out: Path, progress: bool = True,
                 method: str = "plnet"):
    """The resolved TrainConfig of one run: ``method``'s preset, the budget, then ``overrides``
    (and the budget's ``disparity_range`` when the head is the sigmoid disparity head, its
    ``prior_warmup`` when the run has L_pc or L_lc)."""
    from plnet_plugin.baseline.config import TrainConfig

    values = {"method": method, "dataset": "synthetic", "data": str(data), "out": str(out), "height": budget.height,
              "width": budget.width, "batch_size": budget.batch_size, "lr": budget.lr, "max_steps": budget.steps,
              "lr_decay_epochs": [], "seed": seed, "device": budget.device, "progress": progress,
              "save_every": budget.steps, "log_every": max(1, budget.steps // 20), "frame_step": budget.frame_step,
              "pose": budget.pose, "plugins": list(budget.plugins)}
    values.update(overrides)
    config = TrainConfig(**values).resolve()
    if config.head == "disparity":
        low, high = budget.disparity_range
        config = dataclasses.replace(config, min_depth=low, max_depth=high).resolve()
    if config.w_pc or config.w_lc:
        config = dataclasses.replace(config, prior_warmup=budget.prior_warmup).resolve()
    return config


def same_run(stored: dict, identity: dict) -> bool:
    """Whether a finished run's stored config ``stored`` is ``identity``. A field missing from
    ``stored`` (added to TrainConfig after that run) matches when ``identity`` holds its default,
    which is how the older code trained."""
    from plnet_plugin.baseline.config import TrainConfig

    defaults = {f.name: f.default for f in dataclasses.fields(TrainConfig) if f.default is not dataclasses.MISSING}
    missing = {k: v for k, v in identity.items() if k not in stored}
    return (all(k in defaults and defaults[k] == v for k, v in missing.items())
            and all(identity.get(k, object()) == v for k, v in stored.items()))


def train_run(config) -> Path:
    """Train one config (or keep a finished run of the same config); returns its last checkpoint."""
    from plnet_plugin.baseline.trainer import Trainer

    out = Path(config.out)
    checkpoint = out / "checkpoints" / "last.pt"
    done = out / "done.json"
    identity = {k: v for k, v in config.to_dict().items() if k not in DISPLAY_FIELDS}
    if done.is_file() and checkpoint.is_file() and same_run(json.loads(done.read_text()), identity):
        return checkpoint
    Trainer(config).train()
    done.write_text(json.dumps(identity, indent=1) + "\n")
    return checkpoint


def test_dataset(data: Path, budget: AblationBudget):
    """The held-out synthetic test split at the budget's resolution (frames=1), ordered by frame
    number and then room, so that the first images (the figures, ``test_images``) span the rooms."""
    from torch.utils.data import Subset

    from plnet_plugin.data.sequence import SyntheticIndoor

    dataset = SyntheticIndoor(data, "test", height=budget.height, width=budget.width, frames=1)
    order = sorted(range(len(dataset)), key=lambda i: dataset.target(i)[::-1])
    return Subset(dataset, order)


def evaluate_checkpoint(checkpoint: Path, data: Path, budget: AblationBudget, progress: bool = True,
                        examples: int = 0, prior_cache: Path | None = None) -> dict:
    """``evaluate_model`` of a checkpoint on the test split under the ``synthetic`` protocol."""
    from plnet_plugin.baseline.checkpoint import load_depth_model
    from plnet_plugin.baseline.trainer import resolve_device
    from plnet_plugin.evaluation.evaluate import evaluate_model

    device = resolve_device(budget.device)
    model, _ = load_depth_model(checkpoint, map_location=device)
    return evaluate_model(model, test_dataset(data, budget), device=device, protocol="synthetic",
                          max_images=budget.test_images, progress=progress, examples=examples,
                          prior_cache=prior_cache)


class ConstantDepth(torch.nn.Module):
    """The untrained reference: the same depth at every pixel (median scaling makes its value moot).

    Its points X = c p all lie on the plane Z = c, so it scores perfect flatness (and straightness up
    to the width of the line rasters) with no depth at all: a trained row must beat its ``rel``
    before its structure numbers mean anything.
    """

    def __init__(self, height: int, width: int):
        super().__init__()
        self.height, self.width = int(height), int(width)

    def forward(self, image: torch.Tensor, K: torch.Tensor) -> dict[int, dict[str, torch.Tensor]]:
        ones = image.new_ones(image.shape[0], 1, *image.shape[-2:])
        return {0: {"depth": ones, "disp": ones}}


def evaluate_reference(data: Path, budget: AblationBudget, progress: bool = True,
                       prior_cache: Path | None = None) -> dict:
    """``evaluate_model`` of :class:`ConstantDepth` on the test split (what :func:`evaluate_checkpoint`
    gives a trained run)."""
    from plnet_plugin.baseline.trainer import resolve_device
    from plnet_plugin.evaluation.evaluate import evaluate_model

    return evaluate_model(ConstantDepth(budget.height, budget.width), test_dataset(data, budget),
                          device=resolve_device(budget.device), protocol="synthetic", max_images=budget.test_images,
                          progress=progress, prior_cache=prior_cache)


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


def format_table(rows: list[dict], protocol: str) -> str:
    """Table 3's layout for one protocol: mean over seeds (± population std when >1 seed)."""
    lines = ["| ID | Methods | seeds | " + " | ".join(HEADERS) + " |", "|---" * (len(HEADERS) + 3) + "|"]
    for row in (REFERENCE_ROW, *ROWS):
        chosen = [r for r in rows if r["row"] == row and r["protocol"] == protocol]
        if not chosen:
            continue
        cells = []
        for metric in METRICS:
            mean, spread = _mean_spread([r[metric] for r in chosen])
            cells.append(f"{mean:.4f}" + (f" ± {spread:.4f}" if math.isfinite(spread) else ""))
        seeds = "-" if row == REFERENCE_ROW else str(len(chosen))
        lines.append(f"| ({row}) | {ROW_LABELS[row]} | {seeds} | " + " | ".join(cells) + " |")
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


def point_cloud_figure(examples: dict[str, dict], path: Path) -> Path | None:
    """Top-down (x-z) and side (z-y) views of one test image's points: ground truth and each run.

    Args:
        examples: ``{title: evaluate_model example}`` (``pred`` median-scaled, ``gt``, ``valid``,
            ``rgb``); the rays are rebuilt from the example's ``K``.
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
        for row, (i, j, names) in enumerate(((0, 2, ("x", "z")), (2, 1, ("z", "y")))):
            ax = axes[row, column]
            ax.scatter(points[i], points[j], c=colour, s=1.5, linewidths=0)
            ax.set_xlabel(f"{names[0]} (m)")
            ax.set_ylabel(f"{names[1]} (m)")
            if row == 1:
                ax.invert_yaxis()
            ax.set_aspect("equal", adjustable="datalim")
        axes[0, column].set_title(title, fontsize=9)
    fig.suptitle(f"predicted point clouds (median-scaled), test image {first['name']}", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def attach_rays(example: dict, K: torch.Tensor) -> dict:
    """Add ``rays`` (3, H, W) numpy at the example's resolution from intrinsics ``K`` (3, 3)."""
    from plnet_plugin.geometry import pixel_rays

    height, width = example["gt"].shape
    example["rays"] = pixel_rays(K.double()[None], height, width)[0].numpy()
    return example


def run_ablation(budget: AblationBudget, out: Path, work: Path, rows: tuple[str, ...] = tuple(ROWS),
                 progress: bool = True, command: str = "", note: str = "") -> dict:
    """Train and evaluate every (row, seed); write the JSON, the Markdown table and the figure.

    Runs whose folder already holds a finished run of the same config are evaluated, not
    retrained. ``note`` is stored in the JSON and printed under the Markdown title (e.g. to label a
    smoke run).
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
    reference = evaluate_reference(data, budget, progress, prior_cache=work / "pseudo_labels")
    results.extend(result_rows(reference, row=REFERENCE_ROW, seed=None))
    for seed in budget.seeds:
        for row in rows:
            start = time.perf_counter()
            config = train_config(ROWS[row], seed, budget, data, work / "runs" / f"{row}_seed{seed}", progress)
            checkpoint = train_run(config)
            evaluation = evaluate_checkpoint(checkpoint, data, budget, progress, examples=1,
                                             prior_cache=work / "pseudo_labels")
            results.extend(result_rows(evaluation, row=row, seed=seed))
            if seed == budget.seeds[0] and row in ("b", "l"):
                examples[f"({row}) {ROW_LABELS[row]}"] = attach_rays(evaluation["examples"][0], first_K)
            seconds[f"{row}_seed{seed}"] = time.perf_counter() - start
    report = {
        "rows": results,
        "command": command,
        "budget": dataclasses.asdict(budget),
        "note": note,
        "relative_change_l_vs_b": {p: relative_change(results, p) for p in PROTOCOLS},
        "relative_change_b_vs_const": {p: relative_change(results, p, base=REFERENCE_ROW, other="b") for p in PROTOCOLS},
        "seconds": {"total": time.perf_counter() - tic, **seconds},
        "torch_threads": torch.get_num_threads(),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "ablation_synthetic.json").write_text(json.dumps(report, indent=2) + "\n")
    markdown = [f"# Table 3 ablation on the synthetic benchmark\n\n{note}\n\nCommand: `{command}`\n",
                "Budget: " + ", ".join(f"{k}={v}" for k, v in report["budget"].items()) + "\n"]
    for protocol in PROTOCOLS:
        markdown.append(f"## {protocol} instances\n\n{format_table(results, protocol)}\n")
        change = report["relative_change_l_vs_b"][protocol]
        markdown.append("(l) vs (b): " + ", ".join(f"{k} {v:+.1%}" for k, v in change.items()) + "\n")
    (out / "ablation_synthetic.md").write_text("\n".join(markdown))
    if len(examples) == 2:
        point_cloud_figure(examples, out / "ablation_synthetic_points.png")
    return report


def add_budget_arguments(parser: argparse.ArgumentParser, defaults: AblationBudget) -> None:
    """The flags of a training budget shared by ``plnet ablate`` and ``plnet demo``."""
    parser.add_argument("--steps", type=int, default=defaults.steps, help="optimiser steps per run")
    parser.add_argument("--height", type=int, default=defaults.height)
    parser.add_argument("--width", type=int, default=defaults.width)
    parser.add_argument("--batch-size", type=int, default=defaults.batch_size)
    parser.add_argument("--lr", type=float, default=defaults.lr)
    parser.add_argument("--train-scenes", type=int, default=defaults.train_scenes)
    parser.add_argument("--train-frames", type=int, default=defaults.train_frames)
    parser.add_argument("--test-scenes", type=int, default=defaults.test_scenes)
    parser.add_argument("--test-frames", type=int, default=defaults.test_frames)
    parser.add_argument("--frame-step", type=int, default=defaults.frame_step,
                        help="k, source frames at t - k and t + k (default: the synthetic preset, 5)")
    parser.add_argument("--pose", choices=POSE_SOURCES, default=defaults.pose,
                        help="camera motion: the pose network (paper) or the rendered ground truth (control)")
    parser.add_argument("--disparity-range", type=float, nargs=2, default=defaults.disparity_range,
                        metavar=("MIN", "MAX"), help="depth range (m) of the sigmoid disparity head (rows b, d)")
    parser.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bars")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = AblationBudget()
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results"), help="where the results go")
    parser.add_argument("--work", type=Path, default=Path("runs/ablation"), help="data and run folders")
    parser.add_argument("--rows", nargs="+", default=list(ROWS), choices=list(ROWS), help="Table 3 rows to run")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(defaults.seeds), help="training seeds")
    add_budget_arguments(parser, defaults)
    parser.add_argument("--test-images", type=int, default=None, help="evaluate the first N test frames only")
    parser.add_argument("--device", default=defaults.device)
    parser.add_argument("--prior-warmup", type=int, default=defaults.prior_warmup,
                        help="steps over which L_pc and L_lc ramp up from 0 in the rows that have them "
                             "(0 = the paper: on from the start)")
    parser.add_argument("--plugin", dest="plugins", action="append", default=[],
                        help="extra plugin module for every run (repeatable), e.g. gt_prior_labels")
    parser.add_argument("--note", default="", help="a remark stored with the results (e.g. 'smoke run')")


def main(args: argparse.Namespace) -> int:
    try:
        budget = AblationBudget(steps=args.steps, height=args.height, width=args.width, batch_size=args.batch_size,
                                lr=args.lr, seeds=tuple(args.seeds), train_scenes=args.train_scenes,
                                train_frames=args.train_frames, test_scenes=args.test_scenes,
                                test_frames=args.test_frames, test_images=args.test_images,
                                frame_step=args.frame_step, pose=args.pose,
                                disparity_range=tuple(args.disparity_range), device=args.device,
                                prior_warmup=args.prior_warmup, plugins=tuple(args.plugins))
    except ValueError as exc:
        print(f"plnet ablate: error: {exc}", file=sys.stderr)
        return 2
    if sys.argv[1:2] == ["ablate"]:
        command = shlex.join(["plnet", *sys.argv[1:]])
    else:
        command = shlex.join(["python", *sys.argv])
    report = run_ablation(budget, args.out, args.work, tuple(args.rows), args.progress, command, args.note)
    for protocol in PROTOCOLS:
        print(f"\n{protocol} instances\n{format_table(report['rows'], protocol)}")
    print(f"\nwrote {args.out / 'ablation_synthetic.json'} ({report['seconds']['total']:.0f} s)")
    return 0
