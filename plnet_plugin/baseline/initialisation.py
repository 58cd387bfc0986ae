"""Weights a run starts from (``--init``, ``--init-pose``): fine-tuning a trained network.

``--init`` reads the depth network, and the pose network where the file has one, from:

- a training checkpoint of this trainer (``RUN/checkpoints/last.pt``: ``depth.*`` and ``pose.*``);
- the depth-only weights that ``plnet demo`` and ``plnet ablate`` keep (``RUN/model.pt``);
- a plain state dict of the bundled depth network (``torch.save(model.state_dict(), f)``, with or
  without the ``depth.`` or DDP's ``module.`` prefix);
- a Monodepth2 model folder (``models/weights_N`` holding ``encoder.pth`` and ``depth.pth``) or a
  state dict in Monodepth2's layout (``encoder.*``, ``decoder.N.*``): the bundled encoder and
  decoder are Monodepth2's (Godard et al., ICCV 2019, ``networks/depth_decoder.py`` of
  github.com/nianticlabs/monodepth2), so every weight has its place (:func:`monodepth2_names`).

A disparity head goes into a planar head of ``planar_param="disparity"`` exactly
(:meth:`~plnet_plugin.head.PlanarHead.load_disparity_conv`), so that the first prediction of
the planar head is the trained network's depth; other heads must match the run's (a planar head
of coefficients cannot express a sigmoid head's depth). The pose network
comes from the ``--init`` file when it has one, else from ``--init-pose FILE`` (a checkpoint of
this trainer, or a state dict of the bundled pose network), else starts fresh.

Weights that do not fit raise :class:`~plnet_plugin.baseline.checkpoint.CheckpointError`
naming the first few names and the count.
"""

from __future__ import annotations

import re
from pathlib import Path

import torch

from plnet_plugin.baseline.checkpoint import CheckpointError, load_checkpoint, stored_config

#: how many names an error lists before "and N more"
SHOWN_NAMES = 3
#: the files of a Monodepth2 model folder that hold the depth network
MONODEPTH2_FILES = ("encoder.pth", "depth.pth")
#: non-tensor entries Monodepth2 stores beside its encoder weights
MONODEPTH2_EXTRA = ("height", "width", "use_stereo")
#: torchvision's ImageNet classifier, which a depth encoder keeps in its state dict and never runs
CLASSIFIER = "encoder.fc."


def _listing(names: list[str]) -> str:
    shown = ", ".join(names[:SHOWN_NAMES])
    return shown + (f" and {len(names) - SHOWN_NAMES} more" if len(names) > SHOWN_NAMES else "")


def monodepth2_names(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Rename Monodepth2's ``decoder.N.*`` to the bundled decoder's names (encoder names are shared).

    Monodepth2's ``DepthDecoder`` keeps its convolutions in one ``ModuleList`` in the order
    upconv (4, 0), (4, 1), (3, 0), ..., (0, 1), then dispconv 0..3: index 2i is ``upconv_a.i``,
    2i + 1 is ``upconv_b.i`` and 10 + s is the disparity head of scale s.

    Example:
        >>> sorted(monodepth2_names({"decoder.0.conv.conv.weight": 0, "decoder.10.conv.bias": 1}))
        ['decoder.heads.0.conv.bias', 'decoder.upconv_a.0.conv.weight']
    """
    out = {}
    for name, value in state.items():
        match = re.fullmatch(r"decoder\.(\d+)\.(?:conv\.)?conv\.(weight|bias)", name)
        if match is None:
            out[name] = value
            continue
        index, kind = int(match.group(1)), match.group(2)
        if index < 10:
            out[f"decoder.upconv_{'ab'[index % 2]}.{index // 2}.conv.{kind}"] = value
        else:
            out[f"decoder.heads.{index - 10}.conv.{kind}"] = value
    return out


def _depth_state(state: dict, origin: str) -> dict[str, torch.Tensor]:
    """A state dict of any supported layout as ``depth.*`` / ``pose.*`` names of ``SfMModel``."""
    tensors = {k.removeprefix("module."): v for k, v in state.items() if isinstance(v, torch.Tensor)}
    if any(k.startswith(("depth.", "pose.")) for k in tensors):
        return tensors
    if any(re.match(r"decoder\.\d+\.", k) for k in tensors):
        tensors = monodepth2_names(tensors)
    tensors = {k: v for k, v in tensors.items() if not k.startswith(CLASSIFIER)}
    if not any(k.startswith(("encoder.", "decoder.")) for k in tensors):
        raise CheckpointError(f"{origin}: no depth-network weights found (names such as depth.encoder.*, "
                              f"encoder.* or decoder.*; first names: {_listing(sorted(tensors))})")
    return {f"depth.{k}": v for k, v in tensors.items()}


def read_init(path: str | Path, loaded: dict | None = None) -> tuple[dict[str, torch.Tensor], dict | None, str]:
    """The weights of an ``--init`` source as ``SfMModel`` names, its stored config (None for a
    foreign state dict) and a short description of what it is.

    ``loaded`` is the content of the file ``path``, where the caller has read it already (a
    checkpoint is read once).

    Raises:
        CheckpointError: missing or unreadable file, or no depth-network weights in it.
    """
    path = Path(path)
    if path.is_dir():
        files = [path / name for name in MONODEPTH2_FILES if (path / name).is_file()]
        if not files:
            raise CheckpointError(f"--init {str(path)!r} is a folder without {' or '.join(MONODEPTH2_FILES)} "
                                  "(a Monodepth2 model folder); give a checkpoint file such as RUN/model.pt")
        state = {}
        for file in files:
            state.update({k: v for k, v in load_checkpoint(file).items() if k not in MONODEPTH2_EXTRA})
        return _depth_state(state, f"--init {str(path)!r}"), None, "a Monodepth2 model folder"
    ckpt = load_checkpoint(path) if loaded is None else loaded
    if isinstance(ckpt.get("model"), dict) and "config" in ckpt:
        kind = "a training checkpoint" if any(k.startswith("pose.") for k in ckpt["model"]) else "depth weights"
        return _depth_state(ckpt["model"], f"--init {str(path)!r}"), stored_config(ckpt["config"]), kind
    return _depth_state(ckpt, f"--init {str(path)!r}"), None, "a state dict"


def _convert_heads(state: dict[str, torch.Tensor], model: torch.nn.Module, origin: str) -> dict:
    """Disparity-head weights turned into ``"disparity"`` planar heads where the model has those;
    heads of scales the model lacks dropped.

    Raises:
        CheckpointError: a stored head that neither fits nor converts (e.g. a disparity head for
            a planar head of coefficients, which cannot express a sigmoid head's depth).
    """
    from plnet_plugin.head import PlanarHead

    heads = model.depth.decoder.heads
    state = {k: v for k, v in state.items()
             if not (k.startswith("depth.decoder.heads.") and k.split(".")[3] not in heads)}
    for scale, head in heads.items():
        prefix = f"depth.decoder.heads.{scale}."
        stored = {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}
        own = head.state_dict()
        if set(stored) == set(own) and all(stored[k].shape == own[k].shape for k in own):
            continue
        is_disparity = set(stored) == {"conv.weight", "conv.bias"} and stored["conv.weight"].shape[0] == 1
        if not (isinstance(head, PlanarHead) and head.parameterisation == "disparity" and is_disparity):
            kind = "disparity" if is_disparity else "planar" if stored else "no"
            raise CheckpointError(
                f"{origin}: its scale-{scale} head ({kind} head) does not go into this run's {type(head).__name__}"
                + (f" ({head.parameterisation})" if isinstance(head, PlanarHead) else "")
                + "; a disparity network is fine-tuned with the planar head through --head planar "
                  "--planar-param disparity, which starts from its depth exactly")
        head.load_disparity_conv(stored["conv.weight"], stored["conv.bias"])
        state = {k: v for k, v in state.items() if not k.startswith(prefix)}
        state.update({prefix + k: v for k, v in head.state_dict().items()})
    return state


def _load(module: torch.nn.Module, state: dict[str, torch.Tensor], prefix: str, origin: str) -> None:
    """Load the ``prefix`` part of ``state`` into ``module``: every weight must be there and fit."""
    own = {k: v for k, v in module.state_dict().items()}
    given = {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}
    missing = sorted(set(own) - set(given))
    unexpected = sorted(set(given) - set(own))
    shapes = sorted(k for k in set(own) & set(given) if own[k].shape != given[k].shape)
    problems = []
    if missing:
        problems.append(f"{len(missing)} missing ({_listing(missing)})")
    if unexpected:
        problems.append(f"{len(unexpected)} not in this network ({_listing(unexpected)})")
    if shapes:
        sizes = [f"{k} {tuple(given[k].shape)} vs {tuple(own[k].shape)}" for k in shapes]
        problems.append(f"{len(shapes)} of another shape ({_listing(sizes)})")
    if problems:
        raise CheckpointError(f"{origin}: the {prefix.rstrip('.')} network's weights do not fit this run's "
                              f"{len(own)}: " + "; ".join(problems) + " (another --num-layers, --scales or --head?)")
    module.load_state_dict(given)


def _bounded(config) -> bool:
    """Whether a config's depth head maps its output into [min_depth, max_depth]."""
    get = config.get if isinstance(config, dict) else lambda k, d=None: getattr(config, k, d)
    return get("head") == "disparity" or get("planar_param") == "disparity" or bool(get("planar_bounds"))


def _check_meaning(stored: dict | None, config, origin: str, heads: bool, pose: bool) -> None:
    """Refuse weights whose outputs mean something else in this run: a depth range of loaded
    heads, the translation scale of a loaded pose network."""
    if stored is None:
        return
    fields = ["min_depth", "max_depth"] if heads and _bounded(stored) and _bounded(config) else []
    fields += ["pose_translation_scale"] if pose else []
    diff = [f"{f}: file {stored.get(f)!r} vs run {getattr(config, f)!r}" for f in fields
            if stored.get(f) is not None and stored.get(f) != getattr(config, f)]
    if diff:
        raise CheckpointError(f"{origin}: its outputs mean something else in this run ({', '.join(diff)}); "
                              "give the run the same values")


def initialise(model: torch.nn.Module, config, loaded: dict | None = None) -> list[str]:
    """Load ``config.init`` (and ``config.init_pose``) into an ``SfMModel``; returns one line per
    part saying where its weights came from.

    ``loaded`` is the content of the file ``config.init``, where the caller has read it already
    (passed on to :func:`read_init`).

    Raises:
        CheckpointError: a file that is missing or unreadable, or weights that do not fit.
    """
    notes = []
    state, stored, kind = read_init(config.init, loaded)
    origin = f"--init {config.init!r}"
    state = _convert_heads(state, model, origin)
    _check_meaning(stored, config, origin, heads=True, pose=False)
    _load(model.depth, state, "depth.", origin)
    notes.append(f"depth network from {kind} {config.init!r}")
    if model.pose is None:
        return notes
    pose_state, pose_origin, pose_stored = state, origin, stored
    if not any(k.startswith("pose.") for k in state) and getattr(config, "init_pose", None):
        pose_origin = f"--init-pose {config.init_pose!r}"
        ckpt = load_checkpoint(config.init_pose)
        if isinstance(ckpt.get("model"), dict):
            pose_state, pose_stored = ckpt["model"], stored_config(ckpt.get("config", {}))
        else:
            pose_state, pose_stored = {k.removeprefix("module."): v for k, v in ckpt.items()}, None
        if not any(k.startswith("pose.") for k in pose_state):
            pose_state = {f"pose.{k}": v for k, v in pose_state.items() if isinstance(v, torch.Tensor)}
    if any(k.startswith("pose.") for k in pose_state):
        _check_meaning(pose_stored, config, pose_origin, heads=False, pose=True)
        _load(model.pose, pose_state, "pose.", pose_origin)
        notes.append(f"pose network from {pose_origin.split(' ', 1)[1]}")
    else:
        notes.append("pose network: fresh (the --init file has none; --init-pose FILE gives one)")
    return notes
