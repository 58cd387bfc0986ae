"""The training budgets of the experiments.

:class:`AblationBudget` (``plnet ablate``) and :class:`DemoBudget` (``plnet demo``) fix what every
run of an experiment is trained and evaluated with: steps, resolution, batch, learning rate, the
synthetic splits, the camera motion and the device. The ablation adds several seeds, a warm-up of
the consistency terms and extra plugins; the demo trains one seed. Their shared command-line flags
are :mod:`plnet_plugin.experiments.budget_cli`.
"""

from __future__ import annotations

from dataclasses import dataclass

from plnet_plugin.baseline.config import PLANAR_PARAMS, TrainConfig
from plnet_plugin.data.synthetic.trajectory import CAMERA_MOTIONS
from plnet_plugin.line_sides import LINE_SIDES


def training_values(budget) -> dict:
    """The :class:`~plnet_plugin.baseline.config.TrainConfig` fields a budget sets in every run (the
    run's method, seed, data, folder and Table 3 overrides aside; the planar head's settings,
    ``disparity_range`` and ``prior_warmup`` apply to some runs only,
    :func:`~plnet_plugin.experiments.runs.train_config`)."""
    values = {"dataset": "synthetic", "height": budget.height, "width": budget.width, "batch_size": budget.batch_size,
              "lr": budget.lr, "max_steps": budget.steps,
              "lr_decay_epochs": list(getattr(budget, "lr_decay_epochs", ())), "device": budget.device,
              "save_every": max(1, budget.steps // 4), "log_every": max(1, budget.steps // 20),
              "frame_step": budget.frame_step, "pose": budget.pose}
    for name in ("normalise_depth", "pose_translation_scale", "pose_refine"):
        if getattr(budget, name, None) is not None:
            values[name] = getattr(budget, name)
    return values


def check_budget(budget) -> None:
    """Validate the fields of a budget in place (``seeds``/``plugins`` to tuples, ranges to floats).

    The fields that become training settings are checked by
    :meth:`~plnet_plugin.baseline.config.TrainConfig.validate`, on :func:`training_values` with the
    planar head's start, the depth range and the warm-up.

    Raises:
        ValueError: a count below 1, no seeds, an unknown camera motion or line sampling, a learning rate that is
            not positive, a disparity range that is not 0 < min < max, or a training setting
            ``TrainConfig`` refuses (naming the field).
    """
    for name in ("steps", "train_scenes", "train_frames", "test_scenes", "test_frames"):
        if int(getattr(budget, name)) < 1:
            raise ValueError(f"{name} must be >= 1, got {getattr(budget, name)!r}")
    if hasattr(budget, "seeds"):
        if not budget.seeds:
            raise ValueError("seeds must not be empty")
        budget.seeds = tuple(int(s) for s in budget.seeds)
    if budget.camera not in CAMERA_MOTIONS:
        raise ValueError(f"camera must be one of {tuple(CAMERA_MOTIONS)}, got {budget.camera!r}")
    if getattr(budget, "planar_param", "coefficients") not in PLANAR_PARAMS:
        raise ValueError(f"planar_param must be one of {PLANAR_PARAMS}, got {budget.planar_param!r}")
    if getattr(budget, "line_sides", "both") not in LINE_SIDES:
        raise ValueError(f"line_sides must be one of {LINE_SIDES}, got {budget.line_sides!r}")
    if not budget.lr > 0:
        raise ValueError(f"lr must be > 0, got {budget.lr!r}")
    low, high = (float(v) for v in budget.disparity_range)
    if not 0 < low < high:
        raise ValueError(f"disparity_range must be 0 < min < max, got {budget.disparity_range!r}")
    budget.disparity_range = (low, high)
    TrainConfig(**training_values(budget), min_depth=low, max_depth=high, planar_init_depth=budget.planar_init_depth,
                prior_warmup=getattr(budget, "prior_warmup", 0)).validate()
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
        test_scenes, test_frames: synthetic test split (disjoint rooms; why 32 rooms:
            docs/experiments.md, 3.7).
        test_images: evaluate on the first N test frames (None = all).
        frame_step: k, source frames at t - k and t + k (None: the synthetic preset, 5).
        pose: ``"net"`` (the pose network, the paper's setting) or ``"gt"`` (the rendered camera
            motion: a control that isolates what the depth terms do, see docs/experiments.md).
        disparity_range: (min, max) depth of the sigmoid disparity head of rows (b) and (d), and
            of the planar head when it is bounded (Monodepth2's 0.1-10 m by default; with
            ``pose="gt"`` depth is metric and the control uses 0.5-20 m, docs/experiments.md, 3.1).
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
        motion_row: a Table 3 row whose run of the same seed (trained first where it is missing,
            kept with its pose network) gives every run its camera motion, frozen
            (``TrainConfig.motion_from``; :mod:`~plnet_plugin.baseline.motion_reference`), so all
            rows warp with one motion the priors cannot move; runs in ``ROW_seedS_motion_R``
            (None: every run its own motion). Needs ``pose="net"``.
        prior_scale: the weights of PLNet's priors in every row that has them (L_cos on the planar
            head, L_pc, L_lc) times this factor (1: the paper's 0.2, 2.0 and 0.5; L_ds and the
            photometric loss keep theirs; :func:`~plnet_plugin.experiments.rows.row_overrides`).
        hold_depth_contrast: ``TrainConfig.hold_depth_contrast`` of the rows with L_pc or L_lc:
            those terms cannot squeeze the depth contrast (default off: the paper).
        keep_depth_spread: ``TrainConfig.keep_depth_spread`` of the rows with L_pc or L_lc: their
            weight gradient may not lower the depth's spread (default off: the paper).
        line_sides: ``TrainConfig.line_sides`` of the rows with L_lc: ``"both"`` (the paper) or
            ``"split"`` (its sets on one side of each line, :func:`~plnet_plugin.line_sides.split_line_sides`).
        lr_decay_epochs: ``TrainConfig.lr_decay_epochs`` of every run: the learning rate times 0.1
            after each of these epochs (default none: a constant rate; the paper decays once, after
            epoch 15 of 20).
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
    motion_row: str | None = None
    prior_scale: float = 1.0
    hold_depth_contrast: bool = False
    keep_depth_spread: bool = False
    lr_decay_epochs: tuple[int, ...] = ()
    line_sides: str = "both"

    def __post_init__(self) -> None:
        self.lr_decay_epochs = tuple(int(e) for e in self.lr_decay_epochs)
        check_budget(self)
        if not self.prior_scale > 0:
            raise ValueError(f"prior_scale must be > 0 (rows without priors are rows b and e), got {self.prior_scale!r}")
        self.prior_scale = float(self.prior_scale)
        if self.motion_row is not None and self.pose != "net":
            raise ValueError(f"motion_row gives the runs a trained pose network's motion; it needs pose='net', "
                             f"got {self.pose!r}")


@dataclass
class DemoBudget:
    """The budget of ``plnet demo``: one seed, the ablation's train split and eight test rooms.

    The defaults fine-tune, the plugin's main use: a baseline trains 500 steps from scratch, then
    continues 300 steps twice from its weights, as it is and with PLNet's planar head and priors
    at full weight. ``start_steps=None`` trains both methods from scratch instead.
    They warp with the rendered camera motion (``pose="gt"``); why, and what they cost:
    docs/experiments.md, section 2.

    Attributes:
        steps: optimiser steps per method (after the start's, with ``start_steps``).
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
            ``disparity_range`` too (default on; off: unbounded, as the reference code).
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
        prior_warmup: steps over which PLNet's L_pc and L_lc ramp up from 0 (0: full weight from the
            first step, as fine-tuning a trained depth takes; from scratch, the consistency terms
            need a warm-up: docs/experiments.md, section 3.7).
        parallel_runs: trainings run side by side, one single-threaded process each (1: one after
            the other in this process).
        start_steps: None: both methods train ``steps`` from scratch. N: fine-tuning, the plugin's
            main use: the baseline first trains N steps from scratch (``OUT/runs/start``, in this
            process), then both methods continue ``steps`` more from its weights with fresh
            optimisers: the baseline as it is, PLNet with its priors on the planar head of
            ``planar_param="disparity"``, which the trained disparity head converts into exactly
            (so PLNet's first prediction is the baseline's depth). Needs ``planar_param="disparity"``.
    """

    steps: int = 300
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
    prior_warmup: int = 0
    parallel_runs: int = 2
    planar_bounds: bool = True
    planar_init_depth: float | None = 3.0
    planar_param: str = "disparity"
    start_steps: int | None = 500

    def __post_init__(self) -> None:
        check_budget(self)
        if self.parallel_runs < 1:
            raise ValueError(f"parallel_runs must be >= 1, got {self.parallel_runs!r}")
        if self.start_steps is not None and (self.start_steps < 1 or self.planar_param != "disparity"):
            raise ValueError(f"start_steps must be >= 1 and needs planar_param='disparity' (the planar head a "
                             f"disparity head converts into), got {self.start_steps!r} with {self.planar_param!r}")
