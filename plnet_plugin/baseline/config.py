"""Typed training configuration: a dataclass, a YAML/JSON file, and command-line overrides.

Precedence: dataclass defaults < ``--method`` / ``--dataset`` presets < config file < CLI flags.
Fields left ``None`` are filled by :meth:`TrainConfig.resolve` from the method preset
(:data:`METHOD_PRESETS`) and the dataset preset (:data:`DATASET_PRESETS`); NYU's preset is the
paper's schedule (288x384, batch 12, Adam 1e-4, 20 epochs, lr x0.1 after epoch 15).

The prior terms (``head="planar"``, ``smoothness="planar"``, ``w_pc``, ``w_lc``,
``num_plane_sets``, ``num_line_sets``) are plain settings here; the baseline does not implement
them, a prior plugin (the PLNet adapter) reads them in its hooks.

Example:
    >>> cfg = TrainConfig(method="baseline", dataset="nyu").resolve()
    >>> (cfg.head, cfg.photometric, cfg.w_smooth, cfg.batch_size, cfg.height, cfg.width)
    ('disparity', 'min', 0.001, 12, 288, 384)
"""

import argparse
import dataclasses
import json
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from plnet_plugin.data.registry import TRAINING_READERS
from plnet_plugin.validation import is_number
from plnet_plugin.head import PARAMETERISATIONS as PLANAR_PARAMS
from plnet_plugin.line_sides import LINE_SIDES

METHODS = ("baseline", "plnet")
#: training dataset names (:data:`plnet_plugin.data.registry.TRAINING_READERS`)
DATASETS = tuple(TRAINING_READERS)
HEADS = ("disparity", "planar")
SMOOTHNESS = ("none", "disparity", "planar")
PHOTOMETRIC = ("sum", "min")
POSE_SOURCES = ("net", "gt")
DEPTH_SOURCES = ("net", "gt")

#: what ``--method`` sets for the fields left ``None``
METHOD_PRESETS: dict[str, dict[str, Any]] = {
    # Monodepth2 single-scale: sigmoid disparity, L_ds 0.001, per-pixel min + auto-mask.
    "baseline": {"head": "disparity", "smoothness": "disparity", "w_smooth": 0.001, "photometric": "min",
                 "w_pc": 0.0, "w_lc": 0.0},
    # PLNet (Tab. 3 row l): planar coefficients, L_cos 0.2/2^s, L_pc 2.0, L_lc 0.5, summed L_pe.
    "plnet": {"head": "planar", "smoothness": "planar", "w_smooth": 0.2, "photometric": "sum",
              "w_pc": 2.0, "w_lc": 0.5},
}

#: what ``--dataset`` sets for the fields left ``None``
DATASET_PRESETS: dict[str, dict[str, Any]] = {
    # the paper's schedule and Monodepth2's pose path
    "nyu": {"height": 288, "width": 384, "batch_size": 12, "epochs": 20, "lr_decay_epochs": [15], "frame_step": 10,
            "normalise_depth": False, "pose_translation_scale": 0.01, "pose_refine": 0, "prior_warmup": 0},
    "folder": {"height": 288, "width": 384, "batch_size": 12, "epochs": 20, "lr_decay_epochs": [15], "frame_step": 1,
               "normalise_depth": False, "pose_translation_scale": 0.01, "pose_refine": 0, "prior_warmup": 0},
    # from scratch on a CPU: 96x128, the walking camera at k = 5, a pose path whose scale cannot lag
    # the depth's, the pose network's motion refined by direct alignment, and a warm-up of L_pc /
    # L_lc over the first half of 1200 steps (why: docs/self_supervised.md)
    "synthetic": {"height": 96, "width": 128, "batch_size": 4, "epochs": 6, "max_steps": 1200, "lr_decay_epochs": [],
                  "frame_step": 5, "normalise_depth": True, "pose_translation_scale": 0.1, "pose_refine": 5,
                  "prior_warmup": 600},
}


def _opt(default: Any, help: str, choices: tuple | None = None, **extra: Any) -> Any:
    meta = {"help": help, "choices": choices, **extra}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class TrainConfig:
    """Every setting of a training run (see ``plnet train --help`` for one line per field)."""

    # data
    dataset: str = _opt("synthetic", "dataset reader", DATASETS)
    data: str | None = _opt(None, "dataset root; default for synthetic: generated on first use into $PLNET_CACHE")
    height: int | None = _opt(None, "training height (multiple of 32; dataset preset)")
    width: int | None = _opt(None, "training width (multiple of 32; dataset preset)")
    frames: int = _opt(3, "frames per sample: 3 (0, -k, +k) or 5 (0, -2k, -k, +k, +2k)", (3, 5))
    frame_step: int | None = _opt(None, "k, the source frame offset in raw frames (NYU: 10)")
    augment: bool = _opt(True, "flip + colour-jitter augmentation")
    num_workers: int = _opt(0, "DataLoader worker processes")
    # model
    method: str = _opt("plnet", "preset for head, smoothness, photometric and prior weights", METHODS)
    num_layers: int = _opt(18, "ResNet depth of the depth and pose encoders", (18, 34, 50))
    pretrained: str | None = _opt(None, "local ImageNet ResNet state dict (never downloaded)")
    scales: list[int] = _opt([0], "decoder scales trained (PLNet: 0 only; Monodepth2: 0 1 2 3)", nargs="+")
    head: str | None = _opt(None, "depth head: sigmoid disparity or planar coefficients", HEADS)
    min_depth: float = _opt(0.1, "depth range of the disparity head (and of the planar head with planar_bounds), metres")
    max_depth: float = _opt(10.0, "depth range of the disparity head (and of the planar head with planar_bounds), metres")
    modulation: bool = _opt(True, "planar head: angle-halving modulation (Eq. 8)")
    planar_bounds: bool = _opt(False, "planar head: map its inverse depth smoothly into [1/max_depth, 1/min_depth], "
                                      "the disparity head's range (off: unbounded, the reference code)")
    planar_init_depth: float | None = _opt(None, "planar head: start every pixel on the fronto-parallel plane at this "
                                                 "depth in metres (zero weights) instead of PyTorch's random init "
                                                 "(none: random, the reference code)")
    planar_param: str = _opt("coefficients", "planar head: what its three channels predict: the plane coefficients "
                                             "c~ (Eq. 6 and 8, the paper) or a sigmoid inverse depth in [1/max_depth, "
                                             "1/min_depth] and the plane's two slopes (c . p = that inverse depth)",
                             PLANAR_PARAMS)
    pose: str = _opt("net", "camera motion for view synthesis: the pose network, or the data's ground-truth "
                            "poses (synthetic data; a control that isolates the depth terms, metric depth)",
                     POSE_SOURCES)
    normalise_depth: bool | None = _opt(None, "warp with each target depth divided by its mean, so the pose "
                                              "network's translation is in units of the mean depth and neither "
                                              "network's initial scale has to catch up with the other's (pose "
                                              "network only; dataset preset: synthetic on, nyu/folder off as the paper)")
    pose_translation_scale: float | None = _opt(None, "pose decoder: translation per unit of raw output (dataset "
                                                      "preset: synthetic 0.1, nyu/folder 0.01 as Monodepth2)")
    pose_refine: int | None = _opt(None, "Gauss-Newton iterations per pyramid level of direct photometric alignment "
                                         "that refine the pose network's motion on the current depth before the warp "
                                         "(0 = off, the paper; dataset preset: synthetic 5, nyu/folder 0)")
    motion_from: str | None = _opt(None, "warp with the camera motion of a frozen trained run instead of this run's own: "
                                         "FILE is its training checkpoint, or its model.pt with pose.pt beside it; its "
                                         "pose network's motion refined by pose_refine iterations of direct alignment on "
                                         "its own depth, which this run's priors cannot reshape; this run's pose network "
                                         "learns that motion (L_pose) (pose network only; default: the run's own)")
    depth: str = _opt("net", "depth for view synthesis: the depth network, or the data's ground-truth depth "
                             "(synthetic data; a control in which only the pose network learns)", DEPTH_SOURCES)
    # losses
    photometric: str | None = _opt(None, "sum over frames (PLNet) or per-pixel min + auto-mask (Monodepth2)", PHOTOMETRIC)
    alpha: float = _opt(0.85, "SSIM weight in the photometric error")
    smoothness: str | None = _opt(None, "smoothness term: none, L_ds on disparity, L_cos on coefficients", SMOOTHNESS)
    w_smooth: float | None = _opt(None, "smoothness weight at scale 0 (divided by 2^s)")
    w_pc: float | None = _opt(None, "plane consistency L_pc weight (0 = off)")
    w_lc: float | None = _opt(None, "line consistency L_lc weight (0 = off)")
    prior_warmup: int | None = _opt(None, "steps over which w_pc and w_lc ramp linearly up from 0 (0 = on from the "
                                          "start, the paper; dataset preset: synthetic 600, nyu/folder 0; "
                                          "with --init 0, as fine-tuning a trained depth takes)")
    hold_depth_contrast: bool = _opt(False, "L_pc and L_lc get no gradient that squeezes or stretches each image's "
                                            "log depth about its mean, so they can reshape the depth map but not "
                                            "flatten it towards one depth (off: the paper)")
    keep_depth_spread: bool = _opt(False, "L_pc and L_lc step the depth network's weights only in directions "
                                          "that do not lower the predicted log depth's spread: their weight "
                                          "gradient loses its component along the spread's gradient where it "
                                          "points that way (single process; off: the paper)")
    spread_reference: str = _opt("own", "what keep_depth_spread keeps: own, the predicted log depth's spread; "
                                        "motion, its least-squares slope against the log depth of the frozen "
                                        "--motion-from run (the start of a fine-tuning)", ("own", "motion"))
    line_sides: str = _opt("both", "where L_lc draws its 3-point sets: both, anywhere in a line's support, across "
                                   "both sides of the image line (the paper); split, on one side at a time, so "
                                   "that a set lies on one surface at an occlusion or a crease", LINE_SIDES)
    num_plane_sets: int = _opt(512, "N_p, 4-point sets per image for L_pc")
    num_line_sets: int = _opt(128, "N_l, 3-point sets per image for L_lc")
    prior_cache: bool = _opt(True, "read the prior label maps cached by plnet priors (missing ones are computed, "
                                "never written)")
    prior_cache_dir: str | None = _opt(None, "DIR of plnet priors DATA --out DIR, read for the images under DATA "
                                             "(default: the cache beside the images)")
    # optimisation
    batch_size: int | None = _opt(None, "images per step (per process under DDP)")
    lr: float = _opt(1e-4, "Adam learning rate")
    epochs: int | None = _opt(None, "epochs (dataset preset)")
    lr_decay_epochs: list[int] | None = _opt(None, "epochs after which lr is multiplied by lr_gamma", nargs="+")
    lr_gamma: float = _opt(0.1, "lr decay factor")
    max_steps: int | None = _opt(None, "stop after this many steps (overrides epochs)", flag=("--steps", "--max-steps"))
    init: str | None = _opt(None, "fine-tune: start from these weights with a fresh optimiser and schedule: a "
                                  "checkpoint, a run's model.pt (depth only), a state dict of the depth network or a "
                                  "Monodepth2 model folder; a disparity head goes into --planar-param disparity "
                                  "exactly")
    init_pose: str | None = _opt(None, "with --init: the pose network's weights when the --init file has none (a "
                                       "checkpoint or a state dict; default: a fresh pose network)")
    seed: int = _opt(0, "seed of every random draw (data order, augmentation, keysets, init)")
    device: str = _opt("auto", "cpu, cuda, cuda:N or auto")
    amp: bool = _opt(False, "mixed precision (CUDA only)")
    max_nonfinite: int = _opt(10, "stop after this many non-finite losses in a row")
    # run
    out: str | None = _opt(None, "run folder (default runs/<method>)")
    save_every: int = _opt(500, "checkpoint every N steps (plus at the end)")
    keep_checkpoints: int | None = _opt(None, "keep only the newest N step_<N>.pt files; each holds the weights and "
                                              "the optimiser state (default: all)")
    log_every: int = _opt(10, "log scalars every N steps")
    tensorboard: bool = _opt(False, "also write TensorBoard event files")
    progress: bool = _opt(True, "show a progress bar")
    plugins: list[str] = _opt([], "extra plugin modules to register", action="append", flag=("--plugin",))
    entry_points: bool = _opt(True, "load plugins of the 'plnet_plugin' entry-point group")

    def resolve(self) -> "TrainConfig":
        """A copy with ``None`` fields filled from the presets, validated.

        Raises:
            ValueError: an unknown method/dataset/choice, or an inconsistent setting.
        """
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.dataset not in DATASETS:
            raise ValueError(f"dataset must be one of {DATASETS}, got {self.dataset!r}")
        values = dataclasses.asdict(self)
        if values["init"] is not None and values["prior_warmup"] is None:
            values["prior_warmup"] = 0  # the presets' warm-up protects an untrained depth, not a trained one
        for preset in (METHOD_PRESETS[self.method], DATASET_PRESETS[self.dataset]):
            for key, value in preset.items():
                if values[key] is None:
                    values[key] = value
        if values["out"] is None:
            values["out"] = str(Path("runs") / self.method)
        cfg = TrainConfig(**values)
        cfg.validate()
        return cfg

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        for f in dataclasses.fields(self):
            choices = f.metadata.get("choices")
            value = getattr(self, f.name)
            if choices and value is not None and value not in choices:
                raise ValueError(f"{f.name} must be one of {choices}, got {value!r}")
        for name in ("height", "width"):
            value = getattr(self, name)
            if value is not None and (value <= 0 or value % 32):
                raise ValueError(f"{name} must be a positive multiple of 32, got {value}")
        for name in ("batch_size", "epochs", "save_every", "log_every", "max_nonfinite", "frame_step"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"{name} must be >= 1, got {value}")
        if self.max_steps is not None and self.max_steps < 0:
            raise ValueError(f"max_steps must be >= 0, got {self.max_steps}")
        if not self.scales or any(s not in (0, 1, 2, 3) for s in self.scales):
            raise ValueError(f"scales must be a non-empty subset of 0..3, got {self.scales}")
        for name in ("w_smooth", "w_pc", "w_lc"):
            value = getattr(self, name)
            if value is not None and value < 0:
                raise ValueError(f"{name} must be >= 0, got {value}")
        if self.pose == "gt" and self.dataset != "synthetic":
            raise ValueError(f"pose='gt' needs ground-truth camera poses, which only dataset='synthetic' has "
                             f"(got dataset={self.dataset!r})")
        if self.depth == "gt" and self.dataset != "synthetic":
            raise ValueError(f"depth='gt' needs ground-truth depth of every training frame, which only "
                             f"dataset='synthetic' has (got dataset={self.dataset!r})")
        if self.depth == "gt" and self.pose == "gt":
            raise ValueError("depth='gt' with pose='gt' leaves nothing to learn from the photometric loss")
        if self.pose_translation_scale is not None and not self.pose_translation_scale > 0:
            raise ValueError(f"pose_translation_scale must be > 0, got {self.pose_translation_scale}")
        if self.planar_init_depth is not None and not self.planar_init_depth > 0:
            raise ValueError(f"planar_init_depth must be > 0 metres, got {self.planar_init_depth}")
        if self.planar_param == "disparity" and (self.planar_init_depth is not None or self.planar_bounds):
            raise ValueError("planar_param='disparity' is bounded by min_depth/max_depth and starts from its own "
                             "init: it takes neither planar_init_depth nor planar_bounds")
        if self.motion_from is not None and self.pose != "net":
            raise ValueError(f"motion_from replaces the pose network's motion; it needs pose='net', got {self.pose!r}")
        if self.spread_reference == "motion" and (self.motion_from is None or not self.keep_depth_spread):
            raise ValueError("spread_reference='motion' measures keep_depth_spread against the depth of the "
                             "--motion-from run; it needs keep_depth_spread and motion_from")
        if self.pose_refine is not None and self.pose_refine < 0:
            raise ValueError(f"pose_refine must be >= 0, got {self.pose_refine}")
        if self.keep_checkpoints is not None and self.keep_checkpoints < 0:
            raise ValueError(f"keep_checkpoints must be >= 0, got {self.keep_checkpoints}")
        if self.prior_warmup is not None and self.prior_warmup < 0:
            raise ValueError(f"prior_warmup must be >= 0, got {self.prior_warmup}")
        if self.num_workers < 0:
            raise ValueError(f"num_workers must be >= 0, got {self.num_workers}")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON/YAML serialisable, storable in a ``weights_only`` checkpoint)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "TrainConfig":
        """Build from a dict; unknown keys and values of the wrong type raise ValueError (hyphens
        are accepted for underscores; integers are accepted for numbers)."""
        hints = typing.get_type_hints(cls)
        clean = {str(k).replace("-", "_"): v for k, v in values.items()}
        unknown = sorted(set(clean) - set(hints))
        if unknown:
            raise ValueError(f"unknown config keys {unknown}; valid keys: {sorted(hints)}")
        return cls(**{k: _typed(k, v, hints[k]) for k, v in clean.items()})

    @staticmethod
    def read_file(path: str | Path) -> dict[str, Any]:
        """The mapping of field names in a ``.yaml``/``.yml`` or ``.json`` file, checked by
        :meth:`from_dict`.

        Raises:
            FileNotFoundError: no such file.
            ValueError: a folder, another suffix, unreadable text, a syntax error, not a mapping,
                an unknown key or a value of the wrong type; the message names the file.
        """
        path = Path(path)
        if path.is_dir():
            raise ValueError(f"config file {str(path)!r} is a folder, expected a .yaml or .json file")
        if not path.is_file():
            raise FileNotFoundError(f"config file {str(path)!r} not found")
        suffix = path.suffix.lower()
        if suffix not in (".yaml", ".yml", ".json"):
            raise ValueError(f"config file must end in .yaml, .yml or .json, got {str(path)!r}")
        import yaml

        try:
            text = path.read_text()
            values = json.loads(text) if suffix == ".json" else yaml.safe_load(text)
        except (ValueError, yaml.YAMLError) as exc:
            mark = getattr(exc, "problem_mark", None)
            reason = (f"{exc.problem} at line {mark.line + 1}, column {mark.column + 1}"
                      if mark is not None and getattr(exc, "problem", None) else " ".join(str(exc).split()))
            raise ValueError(f"config file {str(path)!r} is not valid {'JSON' if suffix == '.json' else 'YAML'}: "
                             f"{reason}") from None
        if values is None:
            values = {}
        if not isinstance(values, dict):
            raise ValueError(f"config file {str(path)!r} must hold a mapping, got {type(values).__name__}")
        try:
            config = TrainConfig.from_dict(values)
        except ValueError as exc:
            raise ValueError(f"config file {str(path)!r}: {exc}") from None
        return {name: getattr(config, name) for name in (str(k).replace("-", "_") for k in values)}

    @classmethod
    def from_file(cls, path: str | Path) -> "TrainConfig":
        """Read a ``.yaml``/``.yml`` or ``.json`` file holding a mapping of field names
        (:meth:`read_file`); the fields it lacks keep their defaults."""
        return cls.from_dict(cls.read_file(path))

    def save(self, path: str | Path) -> None:
        """Write the config as YAML (``.yaml``/``.yml``) or JSON (otherwise)."""
        path = Path(path)
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            path.write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))
        else:
            path.write_text(json.dumps(self.to_dict(), indent=2) + "\n")


def _typed(name: str, value: Any, hint: Any) -> Any:
    """``value`` checked against the field's type hint. An int or a numeric string (YAML reads
    ``3e-4`` as one) is taken for a float, as a float; a tuple for a list, as a list."""
    options = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
    if value is None and type(None) in options:
        return value
    for option in (o for o in options if o is not type(None)):
        if typing.get_origin(option) is list:
            item = typing.get_args(option)[0]
            if isinstance(value, (list, tuple)) and all(isinstance(v, item) and not isinstance(v, bool) for v in value):
                return list(value)
        elif option is float and isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        elif option is float and isinstance(value, str) and is_number(value):
            return float(value)
        elif isinstance(value, option) and (option is bool or not isinstance(value, bool)):
            return value
    expected = " or ".join("none" if o is type(None) else f"a list of {typing.get_args(o)[0].__name__}"
                           if typing.get_origin(o) is list else o.__name__ for o in options)
    raise ValueError(f"{name} must be {expected}, got {value!r}")


def _field_type(f: dataclasses.Field) -> type:
    hint = typing.get_type_hints(TrainConfig)[f.name]
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) is list:
        return typing.get_args(hint)[0]
    if args:
        inner = args[0]
        return typing.get_args(inner)[0] if typing.get_origin(inner) is list else inner
    return hint


def _default_help(f: dataclasses.Field) -> str:
    """What a flag's help says about its default: the dataclass value or the presets filling it."""
    if f.default is None:
        presets = [(flag, {name: preset[f.name] for name, preset in table.items() if f.name in preset})
                   for flag, table in (("--method", METHOD_PRESETS), ("--dataset", DATASET_PRESETS))]
        for flag, values in presets:
            if values:
                shown = ", ".join(f"{name} {_shown(value)}" for name, value in values.items())
                missing = "" if flag == "--method" or len(values) == len(DATASETS) else ", else none"
                return f"(default: from {flag}: {shown}{missing})"
        return "(default: none)"
    value = f.default_factory() if f.default is dataclasses.MISSING else f.default
    if isinstance(value, bool):
        return f"(default: {'on' if value else 'off'})"
    return f"(default: {_shown(value)})"


def _shown(value: Any) -> str:
    if isinstance(value, list):
        return " ".join(str(v) for v in value) if value else "none"
    return str(value)


def add_config_arguments(parser: argparse.ArgumentParser, names: tuple[str, ...] | None = None) -> None:
    """One ``--flag`` per :class:`TrainConfig` field (of the fields ``names``, when given); defaults
    are ``SUPPRESS`` so only the flags given on the command line override the file and the presets
    (see :func:`config_from_args`). Each help line ends with the field's default, or the preset
    values that fill it."""
    for f in dataclasses.fields(TrainConfig):
        if names is not None and f.name not in names:
            continue
        meta = f.metadata
        flags = meta.get("flag") or ("--" + f.name.replace("_", "-"),)
        kind = _field_type(f)
        help_text = meta["help"] if "default" in meta["help"] else f"{meta['help']} {_default_help(f)}"
        kwargs: dict[str, Any] = {"dest": f.name, "default": argparse.SUPPRESS, "help": help_text}
        if kind is bool:
            parser.add_argument(*flags, action=argparse.BooleanOptionalAction, **kwargs)
            continue
        kwargs["type"] = kind
        kwargs["metavar"] = flags[0].lstrip("-").replace("-", "_").upper()
        if meta.get("choices"):
            kwargs["choices"] = meta["choices"]
        if meta.get("nargs"):
            kwargs["nargs"] = meta["nargs"]
        if meta.get("action"):
            kwargs["action"] = meta["action"]
        parser.add_argument(*flags, **kwargs)


def given_values(args: argparse.Namespace, config_file: str | Path | None = None) -> dict[str, Any]:
    """The settings given: the keys of ``config_file``, then the flags present in ``args`` (those
    of :func:`add_config_arguments` are absent unless typed on the command line)."""
    values = TrainConfig.read_file(config_file) if config_file else {}
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    return {**values, **{key: value for key, value in vars(args).items() if key in names}}


def config_from_args(args: argparse.Namespace, config_file: str | Path | None = None) -> TrainConfig:
    """Dataclass defaults, then ``config_file``, then the flags present in ``args``; resolved."""
    return TrainConfig.from_dict(given_values(args, config_file)).resolve()
