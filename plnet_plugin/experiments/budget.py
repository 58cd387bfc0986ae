"""The training budgets of the experiments and the command-line flags they share.

:class:`AblationBudget` (``plnet ablate``) and :class:`DemoBudget` (``plnet demo``) fix what every
run of an experiment is trained and evaluated with: steps, resolution, batch, learning rate, the
synthetic splits, the camera motion and the device. The ablation adds several seeds, a warm-up of
the consistency terms and extra plugins; the demo trains one seed.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from plnet_plugin.baseline.config import PLANAR_PARAMS, POSE_SOURCES
from plnet_plugin.data.synthetic.trajectory import CAMERA_MOTIONS


def check_budget(budget) -> None:
    """Validate the fields of a budget in place (``seeds``/``plugins`` to tuples, ranges to floats).

    Raises:
        ValueError: a count below 1, a size that is not a positive multiple of 32, an unknown
            pose source, a bad frame step, learning rate, warm-up or disparity range, no seeds.
    """
    for name in ("steps", "batch_size", "train_scenes", "train_frames", "test_scenes", "test_frames"):
        if int(getattr(budget, name)) < 1:
            raise ValueError(f"{name} must be >= 1, got {getattr(budget, name)!r}")
    for name in ("height", "width"):
        value = getattr(budget, name)
        if value < 32 or value % 32:
            raise ValueError(f"{name} must be a positive multiple of 32, got {value!r}")
    if hasattr(budget, "seeds"):
        if not budget.seeds:
            raise ValueError("seeds must not be empty")
        budget.seeds = tuple(int(s) for s in budget.seeds)
    if budget.pose not in POSE_SOURCES:
        raise ValueError(f"pose must be one of {POSE_SOURCES}, got {budget.pose!r}")
    scale = getattr(budget, "pose_translation_scale", None)
    if scale is not None and not scale > 0:
        raise ValueError(f"pose_translation_scale must be > 0, got {scale!r}")
    refine = getattr(budget, "pose_refine", None)
    if refine is not None and refine < 0:
        raise ValueError(f"pose_refine must be >= 0, got {refine!r}")
    if budget.camera not in CAMERA_MOTIONS:
        raise ValueError(f"camera must be one of {tuple(CAMERA_MOTIONS)}, got {budget.camera!r}")
    if budget.frame_step is not None and budget.frame_step < 1:
        raise ValueError(f"frame_step must be >= 1, got {budget.frame_step!r}")
    if getattr(budget, "planar_param", "coefficients") not in PLANAR_PARAMS:
        raise ValueError(f"planar_param must be one of {PLANAR_PARAMS}, got {budget.planar_param!r}")
    if budget.planar_init_depth is not None and not budget.planar_init_depth > 0:
        raise ValueError(f"planar_init_depth must be > 0 metres or None, got {budget.planar_init_depth!r}")
    if getattr(budget, "prior_warmup", 0) < 0:
        raise ValueError(f"prior_warmup must be >= 0, got {budget.prior_warmup!r}")
    if not budget.lr > 0:
        raise ValueError(f"lr must be > 0, got {budget.lr!r}")
    low, high = (float(v) for v in budget.disparity_range)
    if not 0 < low < high:
        raise ValueError(f"disparity_range must be 0 < min < max, got {budget.disparity_range!r}")
    budget.disparity_range = (low, high)
    if hasattr(budget, "plugins"):
        budget.plugins = tuple(str(p) for p in budget.plugins)


@dataclass
class AblationBudget:
    """The fixed budget every row of the ablation is trained with (defaults: the full run on 2 CPU cores).

    Attributes:
        steps: optimiser steps per run.
        height, width: training and evaluation resolution (multiples of 32).
        batch_size: images per step.
        lr: Adam learning rate (the paper's 1e-4).
        seeds: training seeds; every row runs once per seed.
        train_scenes, train_frames: synthetic train split (scenes x frames per scene).
        test_scenes, test_frames: synthetic test split (disjoint rooms). 32 rooms x 10 frames: one
            run's AbsRel ranges from 0.07 to 0.37 between rooms, and 4 rooms x 20 frames ranked
            the heads differently from other held-out rooms (docs/experiments.md).
        test_images: evaluate on the first N test frames (None = all).
        frame_step: k, source frames at t - k and t + k (None: the synthetic preset, 5).
        pose: ``"net"`` (the pose network, the paper's setting) or ``"gt"`` (the rendered camera
            motion: a control that isolates what the depth terms do, see docs/experiments.md).
        disparity_range: (min, max) depth of the sigmoid disparity head of rows (b) and (d), and
            of the planar head when it is bounded (Monodepth2's 0.1-10 m by default). With
            ``pose="gt"`` depth is metric and that range starts the disparity head at 0.19 m, 15x
            nearer than the rooms, where a seed can slide into the sigmoid's flat far end
            (depth = max everywhere); 0.5-20 m starts it at 1 m.
        camera: camera-motion preset of the rendered rooms (``CAMERA_MOTIONS``): ``"walk"``
            (walking pace, steady heading) or ``"handheld"`` (slow, turning to face the room, whose
            flow is mostly rotation; docs/synthetic.md).
        data_seed: base seed of the rendered rooms.
        device: ``cpu``, ``cuda`` or ``auto``.
        prior_warmup: ``TrainConfig.prior_warmup`` of the rows with L_pc or L_lc (0 = the paper:
            the consistency terms are on from the first step); the other rows are unaffected.
        normalise_depth, pose_translation_scale, pose_refine: the pose-network path of every run
            (``TrainConfig`` fields; None: the synthetic preset, a normalised warp, 0.1 and 5
            iterations of direct alignment; ``False``, 0.01 and 0 are Monodepth2's).
        planar_bounds: ``TrainConfig.planar_bounds`` of the planar rows: their inverse depth
            mapped into ``disparity_range`` (default off: unbounded, as the reference code).
        planar_init_depth: ``TrainConfig.planar_init_depth`` of the planar rows: they start as a
            fronto-parallel plane at this depth (metres; None: PyTorch's random init, the
            reference code).
        planar_param: ``TrainConfig.planar_param`` of the planar rows: ``"coefficients"`` (the
            paper's c~) or ``"disparity"`` (a sigmoid inverse depth in ``disparity_range`` and two
            plane slopes; ``PlanarHead``'s docstring).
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
    camera: str = "walk"
    data_seed: int = 0
    device: str = "auto"
    prior_warmup: int = 0
    plugins: tuple[str, ...] = ()
    normalise_depth: bool | None = None
    pose_translation_scale: float | None = None
    pose_refine: int | None = None
    planar_bounds: bool = False
    planar_init_depth: float | None = None
    planar_param: str = "coefficients"

    def __post_init__(self) -> None:
        check_budget(self)


@dataclass
class DemoBudget:
    """The budget of ``plnet demo``: one seed, the ablation's train split and eight test rooms.

    The defaults warp with the rendered camera motion (``pose="gt"``): with the pose network and
    direct alignment, depth from scratch takes the synthetic preset's 1200 steps, half an hour or
    more on 2 CPU cores (docs/self_supervised.md), while with the true motion both methods learn
    depth in the 800 steps that fit the demo's minutes. docs/experiments.md gives the measured
    time of the defaults.

    Attributes:
        steps: optimiser steps per method.
        height, width: training and evaluation resolution (multiples of 32).
        batch_size: images per step.
        lr: Adam learning rate (the paper's 1e-4).
        seed: the training seed of both methods.
        train_scenes, train_frames: synthetic train split (scenes x frames per scene).
        test_scenes, test_frames: synthetic test split (disjoint rooms).
        frame_step: k, source frames at t - k and t + k (None: the synthetic preset, 5).
        pose: ``"gt"`` (the rendered camera motion, metric depth) or ``"net"`` (the pose network).
        disparity_range: (min, max) depth of both heads: the baseline's sigmoid disparity head and
            PLNet's bounded planar head (0.5-20 m: with metric depth, Monodepth2's 0.1-10 m starts
            the disparity head at 0.19 m, 15x nearer than the rooms).
        planar_bounds: ``TrainConfig.planar_bounds`` of PLNet: its planar head predicts depth in
            ``disparity_range`` too (default on; off: unbounded, as the reference code, which
            starts at a median of about 8 m with a tail past 100 m and must then learn the metric
            scale of the rooms; docs/experiments.md, section 2).
        planar_init_depth: ``TrainConfig.planar_init_depth`` of PLNet: its planar head starts as a
            fronto-parallel plane at this depth (default 3 m, about the rooms' median; None:
            PyTorch's random init, the reference code).
        planar_param: ``TrainConfig.planar_param`` of PLNet (``"coefficients"``, the paper's c~, or
            ``"disparity"``, a sigmoid inverse depth in ``disparity_range`` and two plane slopes;
            the latter takes neither ``planar_bounds`` nor ``planar_init_depth``).
        camera: camera-motion preset of the rendered rooms (``CAMERA_MOTIONS``): ``"walk"``
            (walking pace, steady heading) or ``"handheld"`` (slow, turning to face the room, whose
            flow is mostly rotation; docs/synthetic.md).
        data_seed: base seed of the rendered rooms.
        device: ``cpu``, ``cuda`` or ``auto``.
        prior_warmup: steps over which PLNet's L_pc and L_lc ramp up from 0.
        workers: trainings run side by side, one single-threaded process each (1: one after the
            other).
    """

    steps: int = 800
    height: int = 96
    width: int = 128
    batch_size: int = 4
    lr: float = 1e-4
    seed: int = 0
    train_scenes: int = 8
    train_frames: int = 120
    test_scenes: int = 8
    test_frames: int = 10
    frame_step: int | None = None
    pose: str = "gt"
    disparity_range: tuple[float, float] = (0.5, 20.0)
    camera: str = "walk"
    data_seed: int = 0
    device: str = "auto"
    prior_warmup: int = 400
    workers: int = 2
    planar_bounds: bool = True
    planar_init_depth: float | None = 3.0
    planar_param: str = "coefficients"

    def __post_init__(self) -> None:
        check_budget(self)
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers!r}")


def _metres_or_none(text: str) -> float | None:
    """``--planar-init-depth``: a depth > 0 in metres, or ``none``."""
    if text.strip().lower() == "none":
        return None
    from plnet_plugin.cli import positive_float

    return positive_float(text)


def add_budget_arguments(parser: argparse.ArgumentParser, defaults: AblationBudget | DemoBudget) -> None:
    """The flags of a training budget shared by ``plnet ablate`` and ``plnet demo``."""
    from plnet_plugin.cli import int_at_least, positive_float

    positive = int_at_least(1)
    parser.add_argument("--steps", type=positive, default=defaults.steps, help="optimiser steps per run")
    parser.add_argument("--height", type=positive, default=defaults.height,
                        help="training and evaluation height (multiple of 32)")
    parser.add_argument("--width", type=positive, default=defaults.width,
                        help="training and evaluation width (multiple of 32)")
    parser.add_argument("--batch-size", type=positive, default=defaults.batch_size, help="images per step")
    parser.add_argument("--lr", type=positive_float, default=defaults.lr, help="Adam learning rate")
    parser.add_argument("--train-scenes", type=positive, default=defaults.train_scenes, help="synthetic training rooms")
    parser.add_argument("--train-frames", type=positive, default=defaults.train_frames, help="frames per training room")
    parser.add_argument("--test-scenes", type=positive, default=defaults.test_scenes, help="held-out test rooms")
    parser.add_argument("--test-frames", type=positive, default=defaults.test_frames, help="frames per test room")
    parser.add_argument("--frame-step", type=positive, default=defaults.frame_step,
                        help="k, source frames at t - k and t + k (default: the synthetic preset, 5)")
    parser.add_argument("--pose", choices=POSE_SOURCES, default=defaults.pose,
                        help="camera motion: the pose network (paper) or the rendered ground truth (control)")
    parser.add_argument("--disparity-range", type=positive_float, nargs=2, default=defaults.disparity_range,
                        metavar=("MIN", "MAX"),
                        help="depth range (m) of the sigmoid disparity head and of the bounded planar head")
    parser.add_argument("--planar-bounds", action=argparse.BooleanOptionalAction, default=defaults.planar_bounds,
                        help="map the planar head's inverse depth into the --disparity-range "
                             "(--no-planar-bounds: unbounded, the reference code)")
    parser.add_argument("--planar-init-depth", type=_metres_or_none, default=defaults.planar_init_depth,
                        metavar="METRES|none",
                        help="start the planar head as a fronto-parallel plane at this depth (none: PyTorch's random "
                             "init, the reference code)" + ("" if defaults.planar_init_depth else " (default: none)"))
    parser.add_argument("--planar-param", choices=PLANAR_PARAMS, default=defaults.planar_param,
                        help="what the planar head predicts: the paper's plane coefficients c~, or a sigmoid inverse "
                             "depth in --disparity-range and two plane slopes" + f" (default: {defaults.planar_param})")
    parser.add_argument("--camera", choices=tuple(CAMERA_MOTIONS), default=defaults.camera,
                        help="camera motion of the rendered rooms: walk (walking pace, steady heading) or handheld "
                             "(slow, turning to face the room: mostly rotation)")
    parser.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bars")


def budget_arguments(args: argparse.Namespace) -> dict:
    """The values of :func:`add_budget_arguments`' flags, as budget fields."""
    return {"steps": args.steps, "height": args.height, "width": args.width, "batch_size": args.batch_size,
            "lr": args.lr, "train_scenes": args.train_scenes, "train_frames": args.train_frames,
            "test_scenes": args.test_scenes, "test_frames": args.test_frames, "frame_step": args.frame_step,
            "pose": args.pose, "disparity_range": tuple(args.disparity_range), "camera": args.camera,
            "planar_bounds": args.planar_bounds, "planar_init_depth": args.planar_init_depth,
            "planar_param": args.planar_param}
