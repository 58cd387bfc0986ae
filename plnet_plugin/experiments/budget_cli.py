"""The command-line flags of a training budget, shared by ``plnet ablate`` and ``plnet demo``."""

from __future__ import annotations

import argparse

from plnet_plugin.arguments import int_at_least, positive_float
from plnet_plugin.baseline.config import PLANAR_PARAMS, POSE_SOURCES
from plnet_plugin.data.synthetic.trajectory import CAMERA_MOTIONS
from plnet_plugin.experiments.budget import AblationBudget, DemoBudget


def _metres_or_none(text: str) -> float | None:
    """``--planar-init-depth``: a depth > 0 in metres, or ``none``."""
    if text.strip().lower() == "none":
        return None
    return positive_float(text)


def add_budget_arguments(parser: argparse.ArgumentParser, defaults: AblationBudget | DemoBudget) -> None:
    """The flags of a training budget shared by ``plnet ablate`` and ``plnet demo``."""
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
