"""``with_priors``: an sc_depth_pl LightningModule class with PLNet's priors added to its loss."""

from __future__ import annotations

import dataclasses
import pickle
import warnings
from collections.abc import Mapping, Sequence
from contextlib import contextmanager

import torch
from torch import nn

from plnet_plugin.adapters.sc_depth.shims import NULL_LOGGER, offline_imagenet_weights
from plnet_plugin.head import IntrinsicsBoundNet, wrap_depth_net
from plnet_plugin.objective import PLNetPriors, PriorWeights

#: ``with_priors(method=)``: "priors" adds L_pc and L_lc on the system's own depth network, "plnet"
#: also puts a PlanarHead on it and adds L_cos
PRIOR_METHODS = ("priors", "plnet")

#: sc_depth_pl's DepthDecoder: the last (finest, scale 0) block, whose output feeds ``dispconvs[0]``
FEATURE_MODULE, FEATURE_CHANNELS = "decoder.upconvs1.4", 16

#: key of this adapter's entry in the Lightning checkpoint
CHECKPOINT_KEY = "plnet"

LABEL_KEYS = ("plane_labels", "line_labels")


def split_batch(batch) -> tuple[tuple, dict]:
    """An sc_depth_pl batch, optionally followed by the adapter's dict -> (the tuple, the dict)."""
    if not isinstance(batch, Sequence) or isinstance(batch, str) or not batch:
        raise ValueError(f"an sc_depth_pl batch is a tuple or list, got {type(batch).__name__}")
    if isinstance(batch[-1], Mapping):
        return tuple(batch[:-1]), dict(batch[-1])
    return tuple(batch), {}


def batch_intrinsics(core: tuple, extras: Mapping) -> torch.Tensor | None:
    """K (B, 3, 3) of a batch: the extras' ``"K"``, else the last item of ``(tgt, refs, K)`` and
    ``(tgt, pseudo_depth, refs, K)``; None for ``(tgt, depth)`` validation batches."""
    if "K" in extras:
        return extras["K"]
    if len(core) >= 3 and isinstance(core[-1], torch.Tensor) and core[-1].shape[-2:] == (3, 3):
        return core[-1]
    return None


def _channel_view(value, name: str) -> torch.Tensor:
    values = torch.as_tensor(value, dtype=torch.float32).flatten()
    if values.numel() not in (1, 3):
        raise ValueError(f"{name} must be a number or 3 numbers (one per channel), got {value!r}")
    return values.view(1, -1, 1, 1)


def freeze_unused_disparity_convs(depth_net: nn.Module, planar: bool) -> int:
    """Freeze the ``decoder.dispconvs`` of sc_depth_pl's DepthNet whose outputs reach no loss.

    Its ``forward`` returns the finest scale only, so ``dispconvs[1:]`` never get a gradient (and
    ``dispconvs[0]`` neither once PlanarHead predicts the depth). Lightning 2's ``strategy="ddp"``
    (``find_unused_parameters=False``) fails on parameters without a gradient; frozen ones are left
    out of the reduction. Training is unchanged: the optimiser skips parameters without a gradient.

    Returns:
        The number of frozen convolutions (0 when the network has no ``decoder.dispconvs``).
    """
    convs = getattr(getattr(depth_net, "decoder", None), "dispconvs", None)
    if not isinstance(convs, nn.ModuleList):
        return 0
    unused = list(convs) if planar else list(convs)[1:]
    for conv in unused:
        conv.requires_grad_(False)
    return len(unused)


def _rebuild(cls: type, options: dict):
    """An empty instance of ``with_priors(cls, **options)``, for unpickling (its state follows)."""
    system = with_priors(cls, **options)
    return system.__new__(system)


#: settings a stored checkpoint may lack, with the value of the run that wrote it
STORED_SETTING_DEFAULTS = {"line_sides": "both"}


def check_resumed_settings(stored: Mapping | None, settings: Mapping, name: str) -> None:
    """Raise ValueError when a Lightning run resumed from a checkpoint (``Trainer.fit(ckpt_path=...)``)
    was built with other :func:`with_priors` settings than the run that wrote it, naming each
    setting and both values (a checkpoint without stored settings is not checked)."""
    if stored is None:
        return
    stored = {**STORED_SETTING_DEFAULTS, **stored}
    diff = {k: (stored.get(k), v) for k, v in settings.items() if stored.get(k) != v}
    if diff:
        raise ValueError(
            f"resuming from a checkpoint of with_priors({name}) with other settings: "
            + ", ".join(f"{k}: checkpoint {a!r} vs this run {b!r}" for k, (a, b) in diff.items())
            + "; build the class with the checkpoint's settings, or start a new run from its weights "
            "(load_from_checkpoint, then Trainer.fit without ckpt_path)"
        )


def with_priors(
    cls: type,
    method: str = "priors",
    weights: PriorWeights = PriorWeights(),
    warmup: int = 0,
    mean=0.45,
    std=0.225,
    seed: int = 0,
    *,
    num_plane_sets: int = 512,
    num_line_sets: int = 128,
    intrinsics: torch.Tensor | None = None,
    modulation: bool = True,
    feature_module: str = FEATURE_MODULE,
    in_channels: int = FEATURE_CHANNELS,
    line_sides: str = "both",
) -> type:
    """A subclass of an sc_depth_pl system (``SC_Depth``, ``SC_DepthV2``, ``SC_DepthV3``) with PLNet's priors.

    The subclass's ``training_step`` runs the class's own, catches the depth its ``depth_net``
    predicted for the batch's target image, and adds :class:`~plnet_plugin.objective.PLNetPriors`
    on it: L_pc and L_lc on the camera points of that depth (label maps from the batch's extras,
    else extracted from the target image every step), and with ``method="plnet"`` L_cos on
    PlanarHead's coefficients. Images are un-normalised with ``mean`` / ``std`` first (the priors
    and L_cos need [0, 1]). Each weighted term, as added to the loss, is logged with ``self.log``
    as ``train/plnet_cos``, ``train/plnet_pc``, ``train/plnet_lc``.

    Args:
        cls: the framework's LightningModule class; its ``training_step(batch, batch_idx)`` takes
            ``(tgt, refs, K)`` (v1, v2) or ``(tgt, pseudo_depth, refs, K)`` (v3) and calls
            ``self.depth_net(tgt)``.
        method: ``"priors"`` (L_pc + L_lc on the framework's own depth network; checkpoints keep
            its keys) or ``"plnet"`` (``depth_net`` becomes :class:`~plnet_plugin.head.IntrinsicsBoundNet`
            around :func:`~plnet_plugin.head.wrap_depth_net`: PlanarHead on ``feature_module``, rays
            from the batch's K; adds L_cos).
        weights: :class:`~plnet_plugin.objective.PriorWeights` (the paper's: cos 0.2, pc 2.0, lc
            0.5; L_cos needs ``method="plnet"``, so "priors" ignores ``cos``).
        warmup: optimiser steps of the linear L_pc / L_lc warm-up
            (:func:`~plnet_plugin.objective.consistency_warmup` of ``self.global_step``; 0 = off).
        mean, std: the framework's image normalisation (sc_depth_pl: 0.45, 0.225), a number or 3.
        seed: seed of the point sets' private generator; its state is saved in and restored from
            the Lightning checkpoint.
        num_plane_sets, num_line_sets: N_p = 512, N_l = 128.
        line_sides: where L_lc's sets are drawn: ``"both"`` (the paper's) or ``"split"``, one side
            of each line at a time (:class:`~plnet_plugin.objective.PLNetPriors`).
        intrinsics: K (3, 3) at the training resolution for ``method="plnet"`` validation batches
            that carry none (sc_depth_pl's own depth-mode ``ValidationSet``); the adapter's
            :class:`DataModule` puts K in every batch.
        modulation: PlanarHead's angle-halving modulation (the paper's, True).
        feature_module, in_channels: the decoder layer PlanarHead reads (sc_depth_pl's finest
            block, 16 channels); for forks laid out differently.

    Returns:
        The subclass, named ``<cls.__name__>WithPriors``. Build it as the original
        (``system = with_priors(SC_Depth)(hparams)``); load its checkpoints with
        ``with_priors(SC_Depth, method=...).load_from_checkpoint(path)`` and predict with
        ``system.predict_depth(image, K)``. ``Trainer.fit(system, ckpt_path=path)`` continues a
        run only with the settings that wrote ``path`` (:func:`check_resumed_settings`). A
        ``"priors"`` system pickles (``strategy="ddp_spawn"``); a ``"plnet"`` one refuses, naming
        ``strategy="ddp"``.
    """
    options = {"method": method, "weights": weights, "warmup": warmup, "mean": mean, "std": std, "seed": seed,
               "num_plane_sets": num_plane_sets, "num_line_sets": num_line_sets, "intrinsics": intrinsics,
               "modulation": modulation, "feature_module": feature_module, "in_channels": in_channels,
               "line_sides": line_sides}
    if not isinstance(cls, type):
        raise ValueError(f"cls must be a LightningModule class, got {type(cls).__name__}")
    if method not in PRIOR_METHODS:
        raise ValueError(f"method must be one of {PRIOR_METHODS}, got {method!r}")
    if not isinstance(weights, PriorWeights):
        raise ValueError(f"weights must be a PriorWeights, got {type(weights).__name__}")
    if int(warmup) < 0:
        raise ValueError(f"warmup must be >= 0, got {warmup}")
    if method == "priors" and weights.cos > 0:
        weights = PriorWeights(cos=0.0, pc=weights.pc, lc=weights.lc, ssp=weights.ssp)
    mean_view, std_view = _channel_view(mean, "mean"), _channel_view(std, "std")
    planar = method == "plnet"
    settings = {"method": method, "weights": dataclasses.asdict(weights), "warmup": int(warmup),
                "mean": mean_view.flatten().tolist(), "std": std_view.flatten().tolist(), "seed": seed,
                "num_plane_sets": num_plane_sets, "num_line_sets": num_line_sets, "modulation": modulation,
                "feature_module": feature_module, "in_channels": in_channels, "line_sides": line_sides}

    class WithPriors(cls):
        def __init__(self, *args, **kwargs):
            with offline_imagenet_weights():
                super().__init__(*args, **kwargs)
            if not isinstance(getattr(self, "depth_net", None), nn.Module):
                raise ValueError(f"{cls.__name__} has no depth_net module after __init__")
            self.plnet_priors = PLNetPriors(
                weights, num_plane_sets, num_line_sets, extract_labels=True, warmup_steps=int(warmup), seed=seed,
                line_sides=line_sides,
            )
            freeze_unused_disparity_convs(self.depth_net, planar)
            if planar:
                wrapped = wrap_depth_net(self.depth_net, {0: feature_module}, in_channels, modulation)
                self.depth_net = IntrinsicsBoundNet(wrapped, intrinsics=intrinsics)

        def __reduce__(self):
            """Pickled as ``with_priors(cls, ...)`` and the instance's state, so that a process
            started by ``strategy="ddp_spawn"`` rebuilds the class. A ``method="plnet"`` system is
            refused: PlanarHead reads its features through forward hooks, which do not pickle."""
            if planar:
                raise pickle.PicklingError(
                    f"a with_priors({cls.__name__}, method='plnet') system cannot be pickled (PlanarHead reads its "
                    "features through forward hooks), and strategy='ddp_spawn' pickles it: use strategy='ddp'"
                )
            return _rebuild, (cls, options), self.__getstate__()

        @property
        def logger(self):
            """The Lightning logger, or a falsy :class:`~plnet_plugin.adapters.sc_depth.shims.NullLogger`
            on which the checkout's ``self.logger.experiment.add_images`` does nothing."""
            found = super().logger
            return NULL_LOGGER if found is None else found

        @contextmanager
        def _depth_calls(self, K):
            """Record ``(image, outputs)`` of every ``depth_net`` call in the block."""
            if planar:
                with self.depth_net.bind(K) as calls:
                    yield calls
                return
            calls = []
            handle = self.depth_net.register_forward_hook(lambda module, inputs, output: calls.append((inputs[0], output)))
            try:
                yield calls
            finally:
                handle.remove()

        def training_step(self, batch, batch_idx, *args, **kwargs):
            core, extras = split_batch(batch)
            tgt, K = core[0], batch_intrinsics(core, extras)
            if K is None:
                raise ValueError("a training batch must end with K (B, 3, 3): (tgt, refs, K) or (tgt, pseudo_depth, refs, K)")
            with self._depth_calls(K) as calls:
                out = super().training_step(core, batch_idx, *args, **kwargs)
            found = [outputs for image, outputs in calls if image is tgt]
            if not found:
                raise RuntimeError(f"{cls.__name__}.training_step never called self.depth_net on the batch's target image")
            outputs = found[0] if planar else {"depth": found[0]}
            image = tgt * std_view.to(tgt) + mean_view.to(tgt)
            priors_batch = {"K": K, "image": image, **{k: extras[k] for k in LABEL_KEYS if k in extras}}
            terms = self.plnet_priors(outputs, priors_batch, step=self.global_step)
            for name in weights.active():
                self.log(f"train/plnet_{name}", terms[f"loss/{name}"])
            if isinstance(out, Mapping):
                return {**out, "loss": out["loss"] + terms["total"]}
            return out + terms["total"]

        def validation_step(self, batch, batch_idx, *args, **kwargs):
            core, extras = split_batch(batch)
            with self._depth_calls(batch_intrinsics(core, extras)):
                return super().validation_step(core, batch_idx, *args, **kwargs)

        def predict_depth(self, image: torch.Tensor, K: torch.Tensor | None = None) -> torch.Tensor:
            """Depth (B, 1, H, W) of normalised images (B, 3, H, W); ``K`` (B, 3, 3) at (H, W) for "plnet"."""
            with self._depth_calls(K):
                return self.depth_net(image)

        def on_save_checkpoint(self, checkpoint: dict) -> None:
            super().on_save_checkpoint(checkpoint)
            checkpoint[CHECKPOINT_KEY] = {"method": method, "settings": settings,
                                          "generator": self.plnet_priors.get_rng_state()}

        def on_load_checkpoint(self, checkpoint: dict) -> None:
            super().on_load_checkpoint(checkpoint)
            saved = checkpoint.get(CHECKPOINT_KEY)
            if saved is None:
                if planar:
                    self._nest_depth_net_keys(checkpoint["state_dict"])
                return
            if saved["method"] != method:
                raise ValueError(
                    f"the checkpoint was written by with_priors(method={saved['method']!r}); "
                    f"load it with with_priors({cls.__name__}, method={saved['method']!r})"
                )
            if self._trainer is not None and self.trainer.state.fn == "fit":
                check_resumed_settings(saved.get("settings"), settings, cls.__name__)
            if saved["generator"] is not None:
                self.plnet_priors.set_rng_state(saved["generator"])

        def _nest_depth_net_keys(self, state: dict) -> None:
            """A checkpoint of the plain class: its ``depth_net.*`` go under the wrapper, the head keeps its init."""
            for key in [k for k in state if k.startswith("depth_net.") and not k.startswith("depth_net.planar.")]:
                state["depth_net.planar.net." + key[len("depth_net."):]] = state.pop(key)
            heads = self.depth_net.planar.heads.state_dict()
            state.update({f"depth_net.planar.heads.{k}": v.clone() for k, v in heads.items()})
            warnings.warn(
                "initialising PlanarHead's network from a checkpoint without PlanarHead: the head starts untrained",
                stacklevel=3,
            )

    WithPriors.__name__ = WithPriors.__qualname__ = f"{cls.__name__}WithPriors"
    return WithPriors
