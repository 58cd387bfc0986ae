"""The PLNet objective: PLNet's prior losses for one training step of any loop.

:class:`PLNetPriors` is the one place where the prior terms are weighted: the paper's weights, the
per-scale ``w / 2**s`` weighting of the smoothness terms (:func:`scale_weight`), the optional
warm-up of the consistency weights (:func:`consistency_warmup`) and the point-set sizes. A custom
loop calls it once per step, next to its own photometric loss::

    priors = pp.PLNetPriors()                      # the paper's weights, scale 0 only
    terms = priors(outputs, batch, step=step)      # {"loss/cos", "loss/pc", "loss/lc", "total"}
    (photometric + terms["total"]).backward()

It computes, for each scale s in ``scales``, the planar smoothness L_cos (Eq. 7) on the plane
coefficients with weight ``cos / 2**s``, and the plane and line consistency losses L_pc (Eq. 9)
and L_lc (Eq. 10) on the camera points of that scale's depth (upsampled as inverse depth to the
label maps' resolution when it is coarser), optionally P2Net's superpixel plane loss L_ssp; each
term is averaged over the scales, like the paper's total loss. The point sets are drawn once per
call and shared by all scales.

A loop that calls its loss terms scale by scale (the bundled trainer's hooks,
:mod:`plnet_plugin.adapters.plnet`) uses the same object's parts: :meth:`PLNetPriors.keysets` once
per batch, then :meth:`PLNetPriors.smoothness` and :meth:`PLNetPriors.consistency` per scale.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from plnet_plugin.geometry import backproject, pixel_rays
from plnet_plugin.line_sides import LINE_SIDES, split_line_sides
from plnet_plugin.losses.line import line_consistency
from plnet_plugin.losses.plane import plane_consistency
from plnet_plugin.losses.smoothness import planar_smoothness
from plnet_plugin.sampling import sample_keysets
from plnet_plugin.validation import as_label_batch, check_intrinsics, check_tensor


@dataclass(frozen=True)
class PriorWeights:
    """Weights of the prior terms; the defaults are the paper's (Sec. 4.1).

    Attributes:
        cos: planar smoothness L_cos at scale 0 (0.2); scale s uses ``cos / 2**s``.
        pc: plane consistency L_pc (2.0).
        lc: line consistency L_lc (0.5).
        ssp: P2Net's superpixel plane loss L_ssp (0.0 = off; P2Net itself uses 0.05).

    A weight of 0 switches its term off: it is neither computed nor returned.

    Example:
        >>> PriorWeights(ssp=0.05).active()
        ('cos', 'pc', 'lc', 'ssp')
    """

    cos: float = 0.2
    pc: float = 2.0
    lc: float = 0.5
    ssp: float = 0.0

    def __post_init__(self) -> None:
        for name in ("cos", "pc", "lc", "ssp"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"PriorWeights.{name} must be a finite number >= 0, got {value!r}")

    def active(self) -> tuple[str, ...]:
        """Names of the terms with a positive weight, in the order cos, pc, lc, ssp."""
        return tuple(name for name in ("cos", "pc", "lc", "ssp") if getattr(self, name) > 0)


def consistency_warmup(step: int, warmup_steps: int) -> float:
    """Factor on the consistency weights (L_pc, L_lc) at optimiser ``step`` of a linear warm-up.

    The paper switches its priors on from the first step (``warmup_steps = 0``, factor 1). With
    ``warmup_steps = N > 0`` the factor rises linearly from 0 at step 0 to 1 at step N and stays
    there, so the photometric loss shapes the depth before the consistency terms, whose trivial
    minimiser is a single plane, can pull an untrained network flat (docs/experiments.md, 3.7).
    :class:`PLNetPriors` applies it with ``PLNetPriors(warmup_steps=N)`` to the step it is called
    with; the bundled trainer's ``TrainConfig.prior_warmup`` sets N.

    Args:
        step: optimiser steps completed before this one (0 on the first step).
        warmup_steps: length N of the ramp; 0 turns the warm-up off.

    Returns:
        ``min(1, step / N)``, or 1.0 when N is 0.

    Example:
        >>> [consistency_warmup(s, 4) for s in (0, 1, 4, 9)]
        [0.0, 0.25, 1.0, 1.0]
    """
    if step < 0 or warmup_steps < 0:
        raise ValueError(f"step and warmup_steps must be >= 0, got {step} and {warmup_steps}")
    return 1.0 if warmup_steps == 0 else min(1.0, step / warmup_steps)


def scale_weight(weight: float, scale: int) -> float:
    """Weight ``weight / 2**scale`` of a smoothness term at decoder scale s (Monodepth2's, PLNet's).

    Both L_ds (the baseline) and L_cos (Eq. 7) are weighted this way at the coarser scales of a
    multi-scale decoder; scale 0 keeps ``weight``.

    Example:
        >>> [scale_weight(0.2, s) for s in range(3)]
        [0.2, 0.1, 0.05]
    """
    return weight / 2**scale


def _per_scale(value, name: str) -> dict[int, torch.Tensor]:
    """A tensor (scale 0) or a mapping {scale: tensor} -> {scale: tensor}."""
    if isinstance(value, torch.Tensor):
        return {0: value}
    if isinstance(value, Mapping) and all(isinstance(v, torch.Tensor) for v in value.values()):
        return {int(s): v for s, v in value.items()}
    raise ValueError(f"{name} must be a tensor or a dict {{scale: tensor}}, got {type(value).__name__}")


#: keys of a PlanarHead output dict (:class:`~plnet_plugin.head.PlanarHead`); the priors read coeff and depth
HEAD_KEYS = frozenset({"raw", "coeff", "normal", "disp", "depth"})


def _outputs_by_key(outputs: Mapping) -> dict[str, dict[int, torch.Tensor]]:
    """Normalise the accepted ``outputs`` forms to {"coeff": {s: t}, "depth": {s: t}}."""
    if not isinstance(outputs, Mapping) or not outputs:
        raise ValueError(f"outputs must be a non-empty dict, got {type(outputs).__name__}")
    if all(isinstance(k, int) for k in outputs):
        found: dict[str, dict[int, torch.Tensor]] = {"coeff": {}, "depth": {}}
        for scale, head in outputs.items():
            if not isinstance(head, Mapping):
                raise ValueError(f"outputs[{scale}] must be a PlanarHead output dict, got {type(head).__name__}")
            for key in found:
                if key in head:
                    found[key][scale] = head[key]
        return found
    unknown = set(outputs) - HEAD_KEYS
    if unknown:
        raise ValueError(
            f"outputs has unknown keys {sorted(map(str, unknown))}; expected {{scale: head dict}}, one head "
            f"dict (scale 0, keys {sorted(HEAD_KEYS)}) or keys 'coeff' and/or 'depth'"
        )
    return {key: _per_scale(outputs[key], f"outputs[{key!r}]") if key in outputs else {} for key in ("coeff", "depth")}


def _require(per_scale: dict[int, torch.Tensor], scales: tuple[int, ...], what: str, term: str) -> None:
    missing = [s for s in scales if s not in per_scale]
    if missing:
        raise ValueError(
            f"{term} needs outputs {what!r} at scales {missing}; got {what!r} at scales {sorted(per_scale)} "
            f"(set PriorWeights.{term}=0 to switch the term off)"
        )


class PLNetPriors(nn.Module):
    """PLNet's prior losses for one training step of any loop, as a dict of weighted terms.

    Args:
        weights: :class:`PriorWeights` (the paper's by default: cos 0.2, pc 2.0, lc 0.5, ssp 0).
        num_plane_sets: N_p, 4-point sets per image for L_pc (512).
        num_line_sets: N_l, 3-point sets per image for L_lc (128).
        scales: decoder scales to apply the priors at (PLNet trains scale 0 only).
        normalize: divide camera points by each image's mean depth in L_pc and L_lc (True, as
            the reference code).
        hold_depth_contrast: L_pc and L_lc cannot squeeze the image's depth contrast
            (:func:`~plnet_plugin.losses.point_sets.hold_depth_contrast`; False, the paper's).
        line_sides: where L_lc's 3-point sets are drawn: ``"both"`` (the paper's), anywhere in a
            line's support, across both sides of the image line; ``"split"``, on one side at a
            time (:func:`~plnet_plugin.line_sides.split_line_sides`), so that a set lies on one
            surface at an occlusion or a crease.
        extract_labels: when the batch has no label maps, compute them from ``batch["image"]``
            with :class:`~plnet_plugin.priors.sampler.PriorMaskSampler` (superpixels and LSD
            lines, on the CPU, ~0.1-0.5 s per image). False (default): missing labels are an error.
        warmup_steps: N of :func:`consistency_warmup`: the L_pc and L_lc weights rise linearly
            from 0 at step 0 to their value at step N (0, the paper's: full weight from the start).
        seed: seed of the module's own point-set generator (see ``generator`` below); its state
            travels with :meth:`get_rng_state` / :meth:`set_rng_state`, e.g. in checkpoints.

    ``forward(outputs, batch, generator=None, step=0)``:

    - ``outputs``: ``{scale: head dict}`` as returned by :func:`~plnet_plugin.head.wrap_depth_net`
      (a head dict holds ``"coeff"`` (B, 3, h, w) and ``"depth"`` (B, 1, h, w)), one head dict
      (scale 0: ``out[0]`` of that, or what :class:`~plnet_plugin.head.PlanarHead` returns; its
      ``"raw"``, ``"normal"``, ``"disp"`` are ignored), or a dict with keys ``"coeff"`` and/or
      ``"depth"``, each a tensor (scale 0) or ``{scale: tensor}``. L_cos needs ``coeff``; L_pc,
      L_lc and L_ssp need ``depth``.
    - ``batch``: ``"K"`` float (B, 3, 3) intrinsics in pixels at the label maps' resolution (H, W),
      needed by L_pc, L_lc, L_ssp; ``"image"`` float (B, 3, H, W) target image in [0, 1], or
      ``{scale: image at that scale}``, needed by L_cos (a full-resolution image is resized with
      antialiasing to each scale); ``"plane_labels"`` (L_pc, L_ssp) and ``"line_labels"`` (L_lc),
      integer (B, H, W) (or (H, W) for one image), 0 = none. Other keys are ignored.
    - ``generator``: a ``torch.Generator`` on the labels' device for the point sets; None (default)
      uses this module's own, seeded once with ``seed`` on first use. The global RNG is never used.
    - ``step``: optimiser steps completed before this one, for ``warmup_steps``.

    Returns:
        dict of scalar tensors: ``"loss/cos"``, ``"loss/pc"``, ``"loss/lc"``, ``"loss/ssp"`` for the
        terms with a positive weight, each already weighted and averaged over ``scales``, and
        ``"total"``, their sum (a zero when every weight is 0).

    The parts, for a loop that computes its terms scale by scale (the bundled trainer):
    :meth:`keysets` draws the point sets of a batch, :meth:`smoothness` is the weighted L_cos of
    one scale, :meth:`consistency` the weighted, warmed-up L_pc and L_lc of one scale's points.

    Example:
        >>> import torch, plnet_plugin as pp
        >>> K = torch.tensor([[[20.0, 0, 8], [0, 20.0, 6], [0, 0, 1]]])
        >>> head = pp.PlanarHead(in_channels=4)
        >>> out = head(torch.randn(1, 4, 12, 16), pp.pixel_rays(K, 12, 16))
        >>> labels = torch.ones(1, 12, 16, dtype=torch.long)
        >>> batch = {"K": K, "image": torch.rand(1, 3, 12, 16), "plane_labels": labels, "line_labels": labels}
        >>> priors = PLNetPriors(num_plane_sets=32, num_line_sets=8, warmup_steps=100)
        >>> terms = priors({0: out}, batch, step=50)     # L_pc and L_lc at half their weight
        >>> sorted(terms)
        ['loss/cos', 'loss/lc', 'loss/pc', 'total']
        >>> terms["total"].backward()
    """

    def __init__(
        self,
        weights: PriorWeights = PriorWeights(),
        num_plane_sets: int = 512,
        num_line_sets: int = 128,
        scales: tuple[int, ...] = (0,),
        normalize: bool = True,
        extract_labels: bool = False,
        warmup_steps: int = 0,
        seed: int = 0,
        hold_depth_contrast: bool = False,
        line_sides: str = "both",
    ) -> None:
        super().__init__()
        if line_sides not in LINE_SIDES:
            raise ValueError(f"line_sides must be one of {LINE_SIDES}, got {line_sides!r}")
        if not isinstance(weights, PriorWeights):
            raise ValueError(f"weights must be a PriorWeights, got {type(weights).__name__}")
        if int(num_plane_sets) < 1 or int(num_line_sets) < 1:
            raise ValueError(f"num_plane_sets and num_line_sets must be >= 1, got {num_plane_sets}, {num_line_sets}")
        scales = tuple(int(s) for s in scales)
        if not scales or min(scales) < 0 or len(set(scales)) != len(scales):
            raise ValueError(f"scales must be distinct non-negative integers, got {scales}")
        if int(warmup_steps) < 0:
            raise ValueError(f"warmup_steps must be >= 0, got {warmup_steps}")
        self.weights = weights
        self.num_plane_sets = int(num_plane_sets)
        self.num_line_sets = int(num_line_sets)
        self.scales = scales
        self.normalize = normalize
        self.hold_depth_contrast = bool(hold_depth_contrast)
        self.line_sides = line_sides
        self.extract_labels = extract_labels
        self.warmup_steps = int(warmup_steps)
        self.seed = int(seed)
        self._generator: torch.Generator | None = None
        self._pending_rng_state: dict | None = None
        self._label_sampler = None
        self.ssp_loss = None
        if weights.ssp > 0:
            from plnet_plugin.losses.superpixel_plane import SuperpixelPlaneLoss

            self.ssp_loss = SuperpixelPlaneLoss()

    def forward(
        self, outputs: Mapping, batch: Mapping, generator: torch.Generator | None = None, step: int = 0
    ) -> dict:
        if not isinstance(batch, Mapping):
            raise ValueError(f"batch must be a dict, got {type(batch).__name__}")
        found = _outputs_by_key(outputs)
        active = self.weights.active()
        terms: dict[str, torch.Tensor] = {}
        if "cos" in active:
            terms["loss/cos"] = self._smoothness(found["coeff"], batch)
        if {"pc", "lc", "ssp"} & set(active):
            terms.update(self._geometric(found["depth"], batch, active, generator, step))
        if terms:
            terms["total"] = torch.stack(list(terms.values())).sum()
        else:
            reference = next(t for per_scale in found.values() for t in per_scale.values())
            terms["total"] = reference.new_zeros(())
        return terms

    def generator(self, device: torch.device | str) -> torch.Generator:
        """The module's own point-set generator on ``device``, seeded with ``seed`` when first made.

        A state given to :meth:`set_rng_state` is applied when the device type matches. Moving to
        another device type starts a new generator there from ``seed``.
        """
        device = torch.device(device)
        if self._generator is None or self._generator.device.type != device.type:
            self._generator = torch.Generator(device).manual_seed(self.seed)
            pending = self._pending_rng_state
            if pending is not None and pending["device"] == device.type:
                self._generator.set_state(pending["state"])
                self._pending_rng_state = None
        return self._generator

    def get_rng_state(self) -> dict | None:
        """``{"device": type, "state": uint8 tensor}`` of the own generator, or None before first use."""
        if self._generator is None:
            return self._pending_rng_state
        return {"device": self._generator.device.type, "state": self._generator.get_state()}

    def set_rng_state(self, state: dict | None) -> None:
        """Continue the own generator from a :meth:`get_rng_state` result (None: keep ``seed``)."""
        if state is None:
            return
        if set(state) != {"device", "state"}:
            raise ValueError(f"state must be a get_rng_state() dict with 'device' and 'state', got keys {sorted(state)}")
        self._pending_rng_state = {"device": str(state["device"]), "state": state["state"].cpu()}
        self._generator = None

    def keysets(
        self,
        plane_labels: torch.Tensor | None,
        line_labels: torch.Tensor | None,
        generator: torch.Generator | None = None,
        plane_index: tuple[torch.Tensor, torch.Tensor] | None = None,
        line_index: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """The point sets of a batch: ``{"plane": (idx, valid), "line": (idx, valid)}``.

        N_p tetrahedra on ``plane_labels`` and N_l triangles on ``line_labels`` (integer (B, H, W),
        a map given as None is skipped), drawn with :func:`~plnet_plugin.sampling.sample_keysets`
        on the labels' device from ``generator`` (None: the module's own, :meth:`generator`).
        ``plane_index`` / ``line_index`` are optional :func:`~plnet_plugin.sampling.instance_index`
        results computed ahead. With ``line_sides="split"`` the line sets are drawn on
        :func:`~plnet_plugin.line_sides.split_line_sides` of ``line_labels``, so a ``line_index``
        of the unsplit maps is refused.
        """
        if self.line_sides == "split" and line_labels is not None:
            if line_index is not None:
                raise ValueError("line_sides='split' draws on the split line labels: pass line_labels without line_index")
            line_labels = split_line_sides(line_labels)
        if generator is None:
            device = next((maps.device for maps in (plane_labels, line_labels) if maps is not None), "cpu")
            generator = self.generator(device)
        return sample_keysets(
            plane_labels, line_labels, self.num_plane_sets, self.num_line_sets, generator, plane_index, line_index
        )

    def smoothness(self, coeff: torch.Tensor, image: torch.Tensor, scale: int) -> torch.Tensor:
        """Weighted L_cos of one scale: ``scale_weight(cos, scale) * planar_smoothness(coeff, image)``.

        ``coeff`` (B, 3, h, w) plane coefficients and ``image`` (B, 3, h, w) the target at that
        resolution (Eq. 7).
        """
        return scale_weight(self.weights.cos, scale) * planar_smoothness(coeff, image)

    def consistency(self, points: torch.Tensor, keysets: Mapping, step: int = 0) -> dict[str, torch.Tensor]:
        """Weighted L_pc and L_lc of one scale's camera points (B, 3, H, W) on a batch's keysets.

        Each weight is multiplied by ``consistency_warmup(step, warmup_steps)``. Returns
        ``{"pc": ..., "lc": ...}`` for the terms with a positive weight.
        """
        ramp = consistency_warmup(step, self.warmup_steps)
        terms = {}
        if self.weights.pc > 0:
            terms["pc"] = ramp * self.weights.pc * plane_consistency(
                points, normalize=self.normalize, keysets=keysets["plane"], hold_contrast=self.hold_depth_contrast
            )
        if self.weights.lc > 0:
            terms["lc"] = ramp * self.weights.lc * line_consistency(
                points, normalize=self.normalize, keysets=keysets["line"], hold_contrast=self.hold_depth_contrast
            )
        return terms

    def _smoothness(self, coeff: dict[int, torch.Tensor], batch: Mapping) -> torch.Tensor:
        _require(coeff, self.scales, "coeff", "cos")
        if "image" not in batch:
            raise ValueError("cos needs batch['image'], the target image (B, 3, H, W) in [0, 1]")
        images = batch["image"]
        values = []
        for s in self.scales:
            check_tensor(coeff[s], f"outputs coeff at scale {s}", 4, channels=3)
            if isinstance(images, Mapping):
                if s not in images:
                    raise ValueError(f"batch['image'] has no entry for scale {s}; got scales {sorted(images)}")
                image = images[s]
            else:
                image = images
            check_tensor(image, "batch['image']", 4, channels=3)
            if image.shape[-2:] != coeff[s].shape[-2:]:
                image = F.interpolate(image, coeff[s].shape[-2:], mode="bilinear", align_corners=False, antialias=True)
            values.append(self.smoothness(coeff[s], image, s))
        return torch.stack(values).mean()

    def _labels(
        self, batch: Mapping, device: torch.device, size: int
    ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        if "plane_labels" not in batch and "line_labels" not in batch and self.extract_labels:
            if "image" not in batch or not isinstance(batch["image"], torch.Tensor):
                raise ValueError("extract_labels needs batch['image'] as a full-resolution tensor (B, 3, H, W)")
            if self._label_sampler is None:
                from plnet_plugin.priors.sampler import PriorMaskSampler

                self._label_sampler = PriorMaskSampler(cache=False)
            return self._label_sampler.batch_labels(batch["image"])
        labels = []
        for key in ("plane_labels", "line_labels"):
            value = batch.get(key)
            if value is not None:
                value = as_label_batch(value, size, device, f"batch[{key!r}]").to(device)
            labels.append(value)
        return labels[0], labels[1]

    def _geometric(self, depth: dict[int, torch.Tensor], batch: Mapping, active, generator, step: int) -> dict:
        names = [n for n in ("pc", "lc", "ssp") if n in active]
        _require(depth, self.scales, "depth", names[0])
        if "K" not in batch:
            raise ValueError(f"{'/'.join(names)} need batch['K'], intrinsics (B, 3, 3) at the label maps' resolution")
        device = depth[self.scales[0]].device
        plane_labels, line_labels = self._labels(batch, device, depth[self.scales[0]].shape[0])
        needs = {"pc": ("plane_labels", plane_labels), "lc": ("line_labels", line_labels), "ssp": ("plane_labels", plane_labels)}
        for name in names:
            key, value = needs[name]
            if value is None:
                raise ValueError(
                    f"{name} needs batch[{key!r}], integer (B, H, W) label maps (add them with a dataset "
                    "prepare=PriorMaskSampler(), or use PLNetPriors(extract_labels=True))"
                )
        labels = plane_labels if plane_labels is not None else line_labels
        height, width = labels.shape[-2:]
        K = check_intrinsics(batch["K"]).to(device=device, dtype=depth[self.scales[0]].dtype)
        rays = pixel_rays(K, height, width)
        keysets = self.keysets(plane_labels if "pc" in names else None, line_labels if "lc" in names else None, generator)
        values: dict[str, list[torch.Tensor]] = {name: [] for name in names}
        for s in self.scales:
            full = self._full_resolution(depth[s], s, height, width)
            for name, value in self.consistency(backproject(full, rays), keysets, step).items():
                values[name].append(value)
            if "ssp" in names:
                values["ssp"].append(self.weights.ssp * self.ssp_loss(full, rays, plane_labels))
        return {f"loss/{n}": torch.stack(values[n]).mean() for n in names}

    @staticmethod
    def _full_resolution(depth: torch.Tensor, scale: int, height: int, width: int) -> torch.Tensor:
        """Depth (B, 1, h, w) at the labels' (height, width): bilinear on inverse depth when coarser."""
        check_tensor(depth, f"outputs depth at scale {scale}", 4, channels=1)
        if depth.shape[-2:] == (height, width):
            return depth
        if depth.shape[-2] > height or depth.shape[-1] > width:
            raise ValueError(
                f"outputs depth at scale {scale} is {tuple(depth.shape[-2:])}, larger than the label maps {(height, width)}"
            )
        inverse = F.interpolate(1.0 / depth, (height, width), mode="bilinear", align_corners=False)
        return 1.0 / inverse
