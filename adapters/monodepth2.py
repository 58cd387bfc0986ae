"""PLNet in a Monodepth2-family trainer (nianticlabs/monodepth2 at b676244 and its forks).

Three calls, none of which edits the user's checkout::

    from plnet_plugin.adapters import monodepth2 as md2
    md2.apply_compat_shims()              # before importing the checkout's trainer
    from trainer import Trainer           # the user's Monodepth2 checkout, on sys.path
    trainer = Trainer(opts)
    md2.attach(trainer, dataset="synthetic", data="data/synthetic")
    trainer.train()

What :func:`attach` changes, all on the trainer *instance* (the class and the files are untouched):

- ``trainer.models["depth"]`` becomes a :class:`PlanarDisparityDecoder`: the trainer's decoder with
  a :class:`~plnet_plugin.head.PlanarHead` on the features that fed ``dispconv`` at each scale
  (through :func:`~plnet_plugin.head.wrap_depth_net`). It returns ``("disp", s)`` chosen so that the
  trainer's own ``disp_to_depth(disp, min_depth, max_depth)`` gives exactly PlanarHead's depth
  (:func:`depth_to_disp`), plus ``("coeff", s)``, ``("normal", s)``, ``("planar_depth", s)``.
  The heads' parameters join ``parameters_to_train`` and the optimiser.
- ``trainer.process_batch`` first builds the rays of each scale from ``inputs[("K", s)]`` (or takes
  ``inputs[("rays", s)]``) for the heads, then runs the trainer's own ``process_batch``.
- ``trainer.compute_losses`` runs the trainer's own, then adds :class:`~plnet_plugin.objective.PLNetPriors`
  (L_cos with weight 0.2 / 2^s, L_pc 2.0, L_lc 0.5, averaged over ``opt.scales``) to ``losses["loss"]``
  and logs each as ``losses["loss/cos"]``, ``["loss/pc"]``, ``["loss/lc"]``. L_cos replaces the
  disparity smoothness: ``opt.disparity_smoothness`` is set to 0.
- with ``dataset=...``, ``train_loader``, ``val_loader``, ``val_iter`` and ``num_total_steps`` are
  replaced by loaders over this package's datasets, yielding Monodepth2's input dict
  (:class:`Monodepth2Inputs`), and ``run_epoch`` sets the datasets' augmentation epoch.

``method="baseline"`` does only the last point: Monodepth2's own network and losses on our data.

This module imports nothing from Monodepth2; it relies on the trainer's documented attributes
(``opt``, ``models``, ``parameters_to_train``, ``model_optimizer``, ``device``, ``process_batch``,
``compute_losses``, ``run_epoch``) and on the decoder's ``convs[("upconv", s, 1)]`` /
``convs[("dispconv", s)]`` layout.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import DataLoader, Dataset

from plnet_plugin.geometry import pixel_rays, scale_intrinsics
from plnet_plugin.head import wrap_depth_net
from plnet_plugin.objective import PLNetPriors, PriorWeights

#: ``dataset=`` names -> (class in :mod:`plnet_plugin.data`, default train split, default val split)
DATASETS: dict[str, tuple[str, str | None, str | None]] = {
    "synthetic": ("SyntheticIndoor", "train", "test"),
    "nyu": ("NYUDepthV2Train", None, None),
    "folder": ("FolderVideo", None, None),
}

#: ``inputs`` keys of the label maps (B, H, W) int64 at scale 0
LABEL_KEYS = ("plane_labels", "line_labels")

METHODS = ("plnet", "baseline")


# --------------------------------------------------------------------------- compatibility shims


class _JitterParams(tuple):
    """torchvision's ``ColorJitter.get_params`` result that can also be called as a transform.

    Current torchvision returns ``(fn_idx, brightness, contrast, saturation, hue)``; torchvision
    before 0.8 returned a transform, which Monodepth2 calls on each PIL image. Being a tuple keeps
    ``ColorJitter.forward`` (which unpacks it) working; ``__call__`` applies the same adjustments
    in the same order to a PIL image or a tensor.
    """

    def __call__(self, img):
        from torchvision.transforms import functional as TF

        order, *factors = self
        adjust = (TF.adjust_brightness, TF.adjust_contrast, TF.adjust_saturation, TF.adjust_hue)
        for i in order.tolist():
            if factors[i] is not None:
                img = adjust[i](img, factors[i])
        return img


def _shim_antialias() -> bool:
    from PIL import Image

    if hasattr(Image, "ANTIALIAS"):
        return False
    Image.ANTIALIAS = Image.LANCZOS
    return True


def _shim_color_jitter() -> bool:
    from torchvision.transforms import ColorJitter

    current = ColorJitter.get_params
    if getattr(current, "_plnet_shim", False) or callable(current((1.0, 1.0), None, None, None)):
        return False

    def get_params(brightness=None, contrast=None, saturation=None, hue=None):
        ranges = ColorJitter(brightness or 0, contrast or 0, saturation or 0, hue or 0)
        return _JitterParams(current(ranges.brightness, ranges.contrast, ranges.saturation, ranges.hue))

    get_params._plnet_shim = True
    get_params.__doc__ = _JitterParams.__doc__
    ColorJitter.get_params = staticmethod(get_params)
    return True


def _shim_model_urls() -> bool:
    from torchvision.models import resnet

    if hasattr(resnet, "model_urls"):
        return False
    weights = {
        "resnet18": resnet.ResNet18_Weights,
        "resnet34": resnet.ResNet34_Weights,
        "resnet50": resnet.ResNet50_Weights,
        "resnet101": resnet.ResNet101_Weights,
        "resnet152": resnet.ResNet152_Weights,
    }
    resnet.model_urls = {name: enum.IMAGENET1K_V1.url for name, enum in weights.items()}
    return True


def _shim_iterator_next() -> bool:
    from torch.utils.data.dataloader import _BaseDataLoaderIter

    if hasattr(_BaseDataLoaderIter, "next"):
        return False
    _BaseDataLoaderIter.next = lambda self: self.__next__()
    return True


#: shim name -> function applying it when missing; see :func:`apply_compat_shims`
SHIMS = {
    "PIL.Image.ANTIALIAS": _shim_antialias,
    "ColorJitter.get_params": _shim_color_jitter,
    "torchvision.models.resnet.model_urls": _shim_model_urls,
    "DataLoader iterator .next()": _shim_iterator_next,
}


def apply_compat_shims() -> tuple[str, ...]:
    """Restore the four library behaviours Monodepth2 (b676244) needs and current libraries lack.

    Each shim patches only what is missing, so calling this twice (or on old libraries) is
    harmless. Call it before importing the checkout's ``trainer`` module.

    - ``PIL.Image.ANTIALIAS`` (removed in Pillow 10): set to ``Image.LANCZOS``, the same filter.
    - ``torchvision.transforms.ColorJitter.get_params(b, c, s, h)``: returns the current tuple
      ``(fn_idx, b, c, s, h)`` as a tuple that can also be called on an image (what Monodepth2's
      dataset does), so torchvision's own ``ColorJitter`` keeps working. Scalars are accepted as
      in ``ColorJitter(...)``.
    - ``torchvision.models.resnet.model_urls`` (removed in torchvision 0.13), read by Monodepth2's
      multi-image ``ResnetEncoder`` when pretrained: the URLs of torchvision's ``IMAGENET1K_V1``
      weights, the files torchvision itself caches. Nothing is downloaded here; offline, train with
      ``--weights_init scratch`` or put the file in ``$TORCH_HOME/hub/checkpoints``.
    - ``iterator.next()`` (Python 2 style, called by ``Trainer.val``): DataLoader iterators gain a
      ``next`` method equal to ``__next__``.

    Returns:
        The names of the shims applied by this call (empty when nothing was missing).

    Example:
        >>> from PIL import Image
        >>> applied = apply_compat_shims()
        >>> Image.ANTIALIAS == Image.LANCZOS, apply_compat_shims()
        (True, ())
    """
    return tuple(name for name, shim in SHIMS.items() if shim())


# --------------------------------------------------------------------------- depth head


def depth_to_disp(depth: torch.Tensor, min_depth: float, max_depth: float) -> torch.Tensor:
    """The ``disp`` that Monodepth2's ``disp_to_depth(disp, min_depth, max_depth)`` maps onto ``depth``.

    Monodepth2 reads its sigmoid output as scaled inverse depth 1/max + (1/min - 1/max) * disp;
    this is the inverse of that affine map, ``(1/depth - 1/max) / (1/min - 1/max)``. It is outside
    [0, 1] where ``depth`` is outside [min_depth, max_depth], and stays exact under the trainer's
    bilinear upsampling of ``disp`` (an affine map commutes with it).

    Args:
        depth: float (B, 1, H, W), positive.
        min_depth, max_depth: the trainer's ``opt.min_depth`` and ``opt.max_depth``.

    Returns:
        (B, 1, H, W).

    Example:
        >>> d = torch.tensor([0.5, 2.0, 50.0]).view(1, 1, 1, 3)
        >>> disp = depth_to_disp(d, 0.1, 100.0)
        >>> scaled = 1 / 100.0 + (1 / 0.1 - 1 / 100.0) * disp      # Monodepth2's disp_to_depth
        >>> torch.allclose(1 / scaled, d)
        True
    """
    if not 0 < min_depth < max_depth:
        raise ValueError(f"need 0 < min_depth < max_depth, got {min_depth}, {max_depth}")
    low, high = 1.0 / max_depth, 1.0 / min_depth
    return (1.0 / depth - low) / (high - low)


def _first_conv(module: nn.Module, name: str) -> nn.Conv2d:
    conv = next((m for m in module.modules() if isinstance(m, nn.Conv2d)), None)
    if conv is None:
        raise ValueError(f"decoder {name} holds no nn.Conv2d to read its input channels from")
    return conv


class PlanarDisparityDecoder(nn.Module):
    """A Monodepth2 ``DepthDecoder`` whose ``dispconv`` + sigmoid heads are replaced by PlanarHead.

    The features of scale s are the output of ``decoder.convs[("upconv", s, 1)]``, the input of
    ``decoder.convs[("dispconv", s)]``; PlanarHead gets the channels of that ``dispconv``. Pass
    ``feature_modules`` and ``in_channels`` for a fork whose decoder is laid out differently.

    Args:
        decoder: the trainer's ``models["depth"]``.
        scales: the trainer's ``opt.scales``.
        min_depth, max_depth: the trainer's ``opt.min_depth`` and ``opt.max_depth``, used by
            :func:`depth_to_disp`.
        modulation: PlanarHead's angle-halving modulation (True, the paper's).
        bounded: also bound PlanarHead's depth to [min_depth, max_depth] (False: unbounded, as
            PLNet's code).
        feature_modules, in_channels: {scale: dotted module name} and {scale: channels}, or None
            for Monodepth2's layout.

    ``forward(input_features, rays=None)``: the encoder's feature list, and rays
    {scale: (B, 3, H_s, W_s)}; with ``rays=None`` the ``rays`` attribute (set by :func:`attach`'s
    ``process_batch``) is used. Returns Monodepth2's output dict: ``("disp", s)`` (B, 1, H_s, W_s)
    from :func:`depth_to_disp`, ``("coeff", s)`` and ``("normal", s)`` (B, 3, H_s, W_s) and
    ``("planar_depth", s)`` (B, 1, H_s, W_s).
    """

    def __init__(
        self,
        decoder: nn.Module,
        scales: Sequence[int],
        min_depth: float,
        max_depth: float,
        modulation: bool = True,
        bounded: bool = False,
        feature_modules: Mapping[int, str] | None = None,
        in_channels: Mapping[int, int] | None = None,
    ) -> None:
        super().__init__()
        if (feature_modules is None) != (in_channels is None):
            raise ValueError("give both feature_modules and in_channels, or neither (Monodepth2's layout)")
        if feature_modules is None:
            convs = getattr(decoder, "convs", None)
            if not isinstance(convs, Mapping):
                raise ValueError(
                    f"decoder {type(decoder).__name__} has no Monodepth2 'convs' dict; pass feature_modules and in_channels"
                )
            names = {id(m): n for n, m in decoder.named_modules()}
            feature_modules, in_channels = {}, {}
            for s in scales:
                for key in (("upconv", s, 1), ("dispconv", s)):
                    if key not in convs or id(convs[key]) not in names:
                        raise ValueError(f"decoder.convs has no registered module {key}")
                feature_modules[s] = names[id(convs[("upconv", s, 1)])]
                in_channels[s] = _first_conv(convs[("dispconv", s)], f"convs[('dispconv', {s})]").in_channels
        depth_range = (min_depth, max_depth) if bounded else (None, None)
        self.planar = wrap_depth_net(decoder, feature_modules, in_channels, modulation, *depth_range)
        self.min_depth, self.max_depth = float(min_depth), float(max_depth)
        self.rays: dict[int, torch.Tensor] | None = None

    def forward(self, input_features, rays: Mapping[int, torch.Tensor] | None = None) -> dict:
        rays = self.rays if rays is None else rays
        if rays is None:
            raise RuntimeError("PlanarDisparityDecoder needs rays {scale: (B, 3, H_s, W_s)}: pass rays=")
        outputs = {}
        for s, head in self.planar(input_features, rays).items():
            outputs[("disp", s)] = depth_to_disp(head["depth"], self.min_depth, self.max_depth)
            outputs[("coeff", s)] = head["coeff"]
            outputs[("normal", s)] = head["normal"]
            outputs[("planar_depth", s)] = head["depth"]
        return outputs


# --------------------------------------------------------------------------- data


class Monodepth2Inputs(Dataset):
    """This package's sample dicts as Monodepth2's input dicts.

    Args:
        dataset: a dataset returning the sample dict of ``docs/architecture.md`` (``color``,
            ``color_aug`` (F, 3, H, W), ``K`` (3, 3), ``offsets`` (F-1,), optional label maps).
        frame_ids: Monodepth2's ``opt.frame_ids``, 0 first; frame id f is the source at offset
            ``f * frame_step``.
        frame_step: the dataset's frame spacing.
        num_scales: scales 0..num_scales-1 of the pyramid (Monodepth2: 4).
        size: the trainer's ``(opt.height, opt.width)``; samples of another size raise ValueError.

    Each item holds, for f in ``frame_ids`` and s < ``num_scales``: ``("color", f, s)`` and
    ``("color_aug", f, s)`` float (3, H/2^s, W/2^s) (antialiased bilinear resize), ``("K", s)``
    and ``("inv_K", s)`` float (4, 4) at that resolution, ``("rays", s)`` (3, H/2^s, W/2^s), and
    ``"plane_labels"`` / ``"line_labels"`` int64 (H, W) when the sample has them. Only tensors,
    because the trainer moves every value to its device. Depth ground truth is left out on
    purpose: Monodepth2's ``compute_depth_losses`` assumes KITTI's image size and crop.
    """

    def __init__(
        self,
        dataset: Dataset,
        frame_ids: Sequence[int],
        frame_step: int,
        num_scales: int = 4,
        size: tuple[int, int] | None = None,
    ) -> None:
        frame_ids = list(frame_ids)
        if not frame_ids or frame_ids[0] != 0 or not all(isinstance(f, int) for f in frame_ids):
            raise ValueError(f"frame_ids must be integers starting with 0 (no stereo 's'), got {frame_ids}")
        if int(num_scales) < 1:
            raise ValueError(f"num_scales must be >= 1, got {num_scales}")
        self.dataset = dataset
        self.frame_ids = frame_ids
        self.frame_step = int(frame_step)
        self.num_scales = int(num_scales)
        self.size = None if size is None else tuple(size)

    def __len__(self) -> int:
        return len(self.dataset)

    def set_epoch(self, epoch: int) -> None:
        """Forward the augmentation epoch to the dataset when it has one."""
        if hasattr(self.dataset, "set_epoch"):
            self.dataset.set_epoch(epoch)

    def _frame_positions(self, offsets: torch.Tensor) -> list[int]:
        available = [int(o) for o in offsets]
        positions = [0]
        for f in self.frame_ids[1:]:
            if f * self.frame_step not in available:
                raise ValueError(
                    f"frame id {f} needs a source at offset {f * self.frame_step} (frame_step {self.frame_step}); "
                    f"the dataset's offsets are {available}"
                )
            positions.append(1 + available.index(f * self.frame_step))
        return positions

    def __getitem__(self, index: int) -> dict:
        sample = self.dataset[index]
        positions = self._frame_positions(sample["offsets"])
        height, width = sample["color"].shape[-2:]
        if self.size is not None and (height, width) != self.size:
            raise ValueError(f"sample {index} is {height}x{width}, the trainer expects {self.size[0]}x{self.size[1]}")
        inputs: dict = {}
        for s in range(self.num_scales):
            size = (height // 2**s, width // 2**s)
            for key in ("color", "color_aug"):
                frames = sample[key][positions]
                if s > 0:
                    frames = F.interpolate(frames, size, mode="bilinear", align_corners=False, antialias=True)
                for f, frame in zip(self.frame_ids, frames):
                    inputs[(key, f, s)] = frame
            K = torch.eye(4, dtype=sample["K"].dtype)
            K[:3, :3] = scale_intrinsics(sample["K"], size[1] / width, size[0] / height)
            inputs[("K", s)] = K
            inputs[("inv_K", s)] = torch.linalg.inv(K)
            inputs[("rays", s)] = pixel_rays(K[:3, :3], *size)[0]
        for key in LABEL_KEYS:
            if key in sample:
                inputs[key] = sample[key]
        return inputs


def _frame_step(dataset: Dataset, frame_step: int | None) -> int:
    """The given frame step, else the smallest |offset| of a dataset with ``offsets``, else 1."""
    if frame_step is not None:
        return int(frame_step)
    offsets = getattr(dataset, "offsets", None)
    return min(abs(int(o)) for o in offsets) if offsets else 1


def _build_datasets(name: str, data, opt, prepare, frame_step: int | None, splits, seed: int) -> tuple[Dataset, Dataset]:
    from plnet_plugin import data as pp_data

    if name not in DATASETS:
        raise ValueError(f"dataset must be one of {sorted(DATASETS)}, a (train, val) pair of datasets or None, got {name!r}")
    if data is None:
        raise ValueError(f"dataset={name!r} needs data=, the dataset folder")
    class_name, train_split, val_split = DATASETS[name]
    train_split, val_split = splits if splits is not None else (train_split, val_split)
    common = dict(height=opt.height, width=opt.width, frames=len(opt.frame_ids), prepare=prepare, seed=seed)
    if frame_step is not None:
        common["frame_step"] = frame_step
    cls = getattr(pp_data, class_name)
    return cls(data, train_split, augment=True, **common), cls(data, val_split, augment=False, **common)


# --------------------------------------------------------------------------- attach


@dataclass
class Attachment:
    """What :func:`attach` did to a trainer; stored as ``trainer.plnet``.

    Attributes:
        method: "plnet" or "baseline".
        priors: the :class:`PLNetPriors` added to ``compute_losses`` (None for "baseline").
        decoder: the :class:`PlanarDisparityDecoder` now in ``models["depth"]`` (None for "baseline").
        generator: the ``torch.Generator`` (on the trainer's device) of the point sets.
        train_dataset, val_dataset: the :class:`Monodepth2Inputs` behind the new loaders, or None.
    """

    method: str
    priors: PLNetPriors | None
    decoder: PlanarDisparityDecoder | None
    generator: torch.Generator | None
    train_dataset: Monodepth2Inputs | None
    val_dataset: Monodepth2Inputs | None


def _loader(dataset: Monodepth2Inputs, opt, device: torch.device, seed: int) -> DataLoader:
    if len(dataset) < opt.batch_size:
        raise ValueError(
            f"a dataset of {len(dataset)} samples is smaller than opt.batch_size={opt.batch_size}; the trainer "
            "drops incomplete batches (its BackprojectDepth has a fixed batch size)"
        )
    return DataLoader(
        dataset,
        batch_size=opt.batch_size,
        shuffle=True,
        num_workers=opt.num_workers,
        pin_memory=device.type == "cuda",
        drop_last=True,
        generator=torch.Generator().manual_seed(seed),
    )


def _replace_loaders(trainer, train: Dataset, val: Dataset, frame_step: int, seed: int) -> tuple:
    opt = trainer.opt
    num_scales = max(opt.scales) + 1
    size = (opt.height, opt.width)
    train_inputs = Monodepth2Inputs(train, opt.frame_ids, frame_step, num_scales, size)
    val_inputs = Monodepth2Inputs(val, opt.frame_ids, frame_step, num_scales, size)
    trainer.train_loader = _loader(train_inputs, opt, trainer.device, seed)
    trainer.val_loader = _loader(val_inputs, opt, trainer.device, seed + 1)
    trainer.val_iter = iter(trainer.val_loader)
    trainer.num_total_steps = len(train_inputs) // opt.batch_size * opt.num_epochs
    run_epoch = trainer.run_epoch

    def run_epoch_with_epoch_seed():
        train_inputs.set_epoch(getattr(trainer, "epoch", 0))
        return run_epoch()

    trainer.run_epoch = run_epoch_with_epoch_seed
    return train_inputs, val_inputs


def _rays(inputs: dict, scale: int, height: int, width: int) -> torch.Tensor:
    if ("rays", scale) in inputs:
        return inputs[("rays", scale)]
    return pixel_rays(inputs[("K", scale)][:, :3, :3], height // 2**scale, width // 2**scale)


def _attach_plnet(trainer, priors: PLNetPriors, modulation: bool, bounded: bool, feature_modules, in_channels, seed: int):
    opt = trainer.opt
    decoder = PlanarDisparityDecoder(
        trainer.models["depth"], opt.scales, opt.min_depth, opt.max_depth, modulation, bounded, feature_modules, in_channels
    ).to(trainer.device)
    heads = list(decoder.planar.heads.parameters())
    trainer.models["depth"] = decoder
    trainer.parameters_to_train += heads
    first = trainer.model_optimizer.param_groups[0]
    group = {"params": heads}
    if "initial_lr" in first:
        group["initial_lr"] = first["initial_lr"]
    trainer.model_optimizer.add_param_group(group)
    trainer.opt.disparity_smoothness = 0.0
    generator = torch.Generator(device=trainer.device).manual_seed(seed)
    process_batch, compute_losses = trainer.process_batch, trainer.compute_losses

    def process_batch_with_rays(inputs):
        for key, value in inputs.items():
            inputs[key] = value.to(trainer.device)
        decoder.rays = {s: _rays(inputs, s, opt.height, opt.width) for s in opt.scales}
        try:
            return process_batch(inputs)
        finally:
            decoder.rays = None

    def compute_losses_with_priors(inputs, outputs):
        losses = compute_losses(inputs, outputs)
        batch = {
            "K": inputs[("K", 0)][:, :3, :3],
            "image": {s: inputs[("color", 0, s)] for s in opt.scales},
            **{key: inputs[key] for key in LABEL_KEYS if key in inputs},
        }
        if priors.extract_labels and not any(key in inputs for key in LABEL_KEYS):
            batch["image"] = inputs[("color", 0, 0)]
        predictions = {
            "coeff": {s: outputs[("coeff", s)] for s in opt.scales},
            "depth": {s: outputs[("depth", 0, s)] for s in opt.scales},
        }
        terms = priors(predictions, batch, generator=generator)
        losses["loss"] = losses["loss"] + terms.pop("total")
        losses.update(terms)
        return losses

    trainer.process_batch = process_batch_with_rays
    trainer.compute_losses = compute_losses_with_priors
    return decoder, generator


def attach(
    trainer,
    dataset: str | tuple[Dataset, Dataset] | None = "synthetic",
    data=None,
    method: str = "plnet",
    *,
    weights: PriorWeights = PriorWeights(),
    num_plane_sets: int = 512,
    num_line_sets: int = 128,
    frame_step: int | None = None,
    splits: tuple[str | None, str | None] | None = None,
    modulation: bool = True,
    bounded: bool = False,
    extract_labels: bool = False,
    feature_modules: Mapping[int, str] | None = None,
    in_channels: Mapping[int, int] | None = None,
    seed: int = 0,
) -> Attachment:
    """Put PLNet (or only this package's data) into a Monodepth2 ``Trainer`` instance.

    Call once, after ``Trainer(opts)`` and before ``trainer.train()`` or ``trainer.process_batch``.
    See the module docstring for exactly what changes; nothing is written to the checkout.

    Args:
        trainer: a Monodepth2 ``Trainer`` (or a fork's, with the same attributes).
        dataset: ``"synthetic"``, ``"nyu"`` or ``"folder"`` (this package's readers of ``data``),
            a ``(train, val)`` pair of datasets returning this package's sample dicts, or None to
            keep the trainer's own loaders (PLNet then needs ``extract_labels=True``, or loaders
            that provide ``"plane_labels"``/``"line_labels"``).
        data: the dataset folder for a named ``dataset``.
        method: ``"plnet"`` (PlanarHead + L_cos, L_pc, L_lc) or ``"baseline"`` (the trainer's own
            network and losses, for a fair comparison on the same data).
        weights: :class:`PriorWeights` (the paper's: cos 0.2, pc 2.0, lc 0.5).
        num_plane_sets, num_line_sets: N_p = 512, N_l = 128.
        frame_step: frame spacing for a named dataset (None: the reader's default) or of the
            given datasets (None: 1); Monodepth2's frame id f is the source at ``f * frame_step``.
        splits: ``(train split, val split)`` for a named dataset (None: ``DATASETS``' defaults).
        modulation, bounded, feature_modules, in_channels: see :class:`PlanarDisparityDecoder`.
        extract_labels: compute the label maps on the fly from ``("color", 0, 0)`` when the
            loaders do not provide them (slow; see :class:`PLNetPriors`).
        seed: seeds the loaders' shuffling, the augmentation and the point sets.

    Returns:
        The :class:`Attachment`, also stored as ``trainer.plnet``.

    Example (with Monodepth2's ``train.py`` options)::

        trainer = Trainer(opts)
        md2.attach(trainer, dataset="synthetic", data="data/synthetic")
        trainer.train()
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if getattr(trainer, "plnet", None) is not None:
        raise ValueError("this trainer already has an attachment (trainer.plnet); build a new Trainer")
    missing = [a for a in ("opt", "models", "parameters_to_train", "model_optimizer", "device") if not hasattr(trainer, a)]
    if missing:
        raise ValueError(f"trainer lacks Monodepth2 Trainer attributes {missing}")
    opt = trainer.opt
    priors = None
    if method == "plnet":
        priors = PLNetPriors(weights, num_plane_sets, num_line_sets, tuple(opt.scales), extract_labels=extract_labels)
    train_inputs = val_inputs = None
    if dataset is not None:
        if isinstance(dataset, str):
            prepare = None
            if method == "plnet":
                from plnet_plugin.priors.sampler import PriorMaskSampler

                prepare = PriorMaskSampler(num_plane_sets=num_plane_sets, num_line_sets=num_line_sets)
            train, val = _build_datasets(dataset, data, opt, prepare, frame_step, splits, seed)
        elif isinstance(dataset, Sequence) and len(dataset) == 2:
            train, val = dataset
        else:
            raise ValueError(f"dataset must be a name, a (train, val) pair of datasets or None, got {type(dataset).__name__}")
        train_inputs, val_inputs = _replace_loaders(trainer, train, val, _frame_step(train, frame_step), seed)
    decoder = generator = None
    if method == "plnet":
        decoder, generator = _attach_plnet(trainer, priors, modulation, bounded, feature_modules, in_channels, seed)
    trainer.plnet = Attachment(method, priors, decoder, generator, train_inputs, val_inputs)
    return trainer.plnet
