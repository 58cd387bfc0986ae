"""Method swapping: :func:`attach` puts PLNet (or only this package's data) into a Monodepth2 ``Trainer`` instance.

See :mod:`plnet_plugin.adapters.monodepth2` for exactly what changes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch
from torch.utils.data import DataLoader, Dataset

from plnet_plugin.adapters.monodepth2.decoder import PlanarDisparityDecoder
from plnet_plugin.adapters.monodepth2.inputs import LABEL_KEYS, Monodepth2Inputs, build_datasets, dataset_frame_step
from plnet_plugin.baseline.config import METHODS
from plnet_plugin.geometry import pixel_rays
from plnet_plugin.objective import PLNetPriors, PriorWeights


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
        terms = priors(predictions, batch, generator=generator, step=getattr(trainer, "step", 0))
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
    warmup_steps: int = 0,
    feature_modules: Mapping[int, str] | None = None,
    in_channels: Mapping[int, int] | None = None,
    seed: int = 0,
    line_sides: str = "both",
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
        warmup_steps: ramp the L_pc and L_lc weights up from 0 over the trainer's first N steps
            (``trainer.step``; see :func:`~plnet_plugin.objective.consistency_warmup`); 0, the
            paper's, applies them fully from the start.
        seed: seeds the loaders' shuffling, the augmentation and the point sets.
        line_sides: where L_lc's sets are drawn: ``"both"`` (the paper's) or ``"split"``, one side
            of each line at a time (:class:`PLNetPriors`).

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
        priors = PLNetPriors(weights, num_plane_sets, num_line_sets, tuple(opt.scales), extract_labels=extract_labels,
                             warmup_steps=warmup_steps, line_sides=line_sides)
    train_inputs = val_inputs = None
    if dataset is not None:
        if isinstance(dataset, str):
            prepare = None
            if method == "plnet":
                from plnet_plugin.priors.sampler import PriorMaskSampler

                prepare = PriorMaskSampler(num_plane_sets=num_plane_sets, num_line_sets=num_line_sets)
            train, val, step = build_datasets(dataset, data, opt, prepare, frame_step, splits, seed)
        elif isinstance(dataset, Sequence) and len(dataset) == 2:
            train, val = dataset
            step = dataset_frame_step(train, frame_step)
        else:
            raise ValueError(f"dataset must be a name, a (train, val) pair of datasets or None, got {type(dataset).__name__}")
        train_inputs, val_inputs = _replace_loaders(trainer, train, val, step, seed)
    decoder = generator = None
    if method == "plnet":
        decoder, generator = _attach_plnet(trainer, priors, modulation, bounded, feature_modules, in_channels, seed)
    trainer.plnet = Attachment(method, priors, decoder, generator, train_inputs, val_inputs)
    return trainer.plnet
