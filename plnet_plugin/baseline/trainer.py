"""The training loop of the bundled baseline: data, model, hooks, logging, checkpoints, DDP, AMP.

One step: the batch goes to the device (``plnet_on_batch``), then
:func:`~plnet_plugin.baseline.batch_losses.batch_losses` runs the networks, warps the source frames
and collects the loss terms of the hooks (:mod:`plnet_plugin.baseline.hookspec`). A non-finite
total skips the optimiser step (with a warning and a counter) and ``max_nonfinite`` in a row stop
the run.

Reproducibility: the data order comes from
:class:`~plnet_plugin.baseline.sampler.ResumableSampler` (a permutation per epoch
from the seed, sharded over DDP ranks, restartable mid-epoch), the dataset's augmentation is
seeded by (seed, epoch, index), and every other random draw uses RNGs whose states are saved in
the checkpoint, so a resumed run on CPU with ``num_workers=0`` repeats the uninterrupted run
exactly.
"""

from __future__ import annotations

import dataclasses
import os
import random
import shutil
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from plnet_plugin.baseline.batch_losses import batch_losses
from plnet_plugin.baseline.checkpoint import (
    REQUIRED_KEYS,
    CheckpointError,
    check_compatible,
    load_checkpoint,
    load_state,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from plnet_plugin.baseline.config import TrainConfig
from plnet_plugin.baseline.dataset import build_dataset
from plnet_plugin.baseline.initialisation import initialise
from plnet_plugin.baseline.interruption import (
    StopSignals,
    agree_to_stop,
    next_batch,
    stop_error,
)
from plnet_plugin.baseline.model import build_sfm_model
from plnet_plugin.baseline.plugins import (
    PrepareSample,
    make_plugin_manager,
    plugin_names,
)
from plnet_plugin.baseline.motion_reference import load_motion_reference
from plnet_plugin.baseline.pose import pose_scalars
from plnet_plugin.baseline.resume import check_resume, checkpoint_path, read_stored_config, truncate_metrics
from plnet_plugin.baseline.run_folder import (
    check_run_folder,
    clear_run_folder,
    prune_step_checkpoints,
    remove_stale_temporaries,
)
from plnet_plugin.baseline.runtime import (
    all_ranks_reduce,
    init_distributed,
    on_main_first,
    resolve_device,
    wrap_ddp,
)
from plnet_plugin.baseline.sampler import ResumableSampler, seed_worker
from plnet_plugin.baseline.sinks import RunLog
from plnet_plugin.baseline.spread_projection import CONSISTENCY_TERMS, backward_keeping_spread
from plnet_plugin.validation import value_checks


class NonFiniteLossError(RuntimeError):
    """Raised when ``max_nonfinite`` consecutive steps had a non-finite loss."""


class Trainer:
    """Train the depth and pose networks of a resolved :class:`TrainConfig`.

    Args:
        config: the run's settings (resolved here if it is not yet).
        make_dataset: ``make_dataset(prepare) -> Dataset`` returning samples in the layout of
            ``docs/architecture.md``; default :func:`~plnet_plugin.baseline.dataset.build_dataset`
            from ``config.dataset``.
        plugins: extra plugin objects or module names (besides ``config.plugins``).
        resume: checkpoint to continue from (``"last"``: ``<out>/checkpoints/last.pt``); ``config``
            must equal the settings stored in it but for
            :data:`~plnet_plugin.baseline.resume.RESUMABLE_FIELDS`, else
            :class:`~plnet_plugin.baseline.checkpoint.CheckpointError` before anything is built.
        overwrite: start afresh in a run folder that holds a run, deleting its files first
            (:func:`~plnet_plugin.baseline.run_folder.clear_run_folder`); without it or ``resume``
            such a folder raises :class:`~plnet_plugin.baseline.run_folder.RunExistsError` before
            anything is built.

    Example:
        >>> trainer = Trainer(TrainConfig(max_steps=2, out="runs/x"))   # doctest: +SKIP
        >>> summary = trainer.train()                                    # doctest: +SKIP
    """

    def __init__(
        self,
        config: TrainConfig,
        make_dataset: Callable[[Callable[[dict], None]], Dataset] | None = None,
        plugins: tuple = (),
        resume: str | Path | None = None,
        overwrite: bool = False,
    ):
        self.cfg = cfg = config.resolve()
        self.device = resolve_device(cfg.device)
        self.rank, self.world_size = init_distributed(self.device)
        if cfg.keep_depth_spread and self.world_size > 1:
            raise ValueError("keep_depth_spread takes the weight gradients apart outside DistributedDataParallel's "
                             f"reduction; train it in one process (world size {self.world_size})")
        self.is_main = self.rank == 0
        if cfg.amp and self.device.type != "cuda":
            raise ValueError(f"--amp needs a CUDA device, got device {str(self.device)!r}")
        self.out = Path(cfg.out)
        self.ckpt_dir = self.out / "checkpoints"
        resume = None if resume is None else checkpoint_path(self.out, resume)
        check_run_folder(self.out, resume, overwrite)
        if resume is not None:
            check_resume(resume, read_stored_config(resume), cfg)
        self.overwrite = overwrite

        torch.manual_seed(cfg.seed)
        np.random.seed(cfg.seed % 2**32)
        random.seed(cfg.seed)
        self.pm = make_plugin_manager(list(cfg.plugins) + list(plugins), cfg.entry_points)
        prepare = PrepareSample(cfg, self.pm, cfg.plugins, cfg.entry_points)
        self.dataset = (make_dataset or (lambda p: build_dataset(cfg, p)))(prepare)
        self.sampler = ResumableSampler(len(self.dataset), cfg.seed, self.rank, self.world_size)
        self.steps_per_epoch = self.sampler.per_rank // cfg.batch_size
        if self.steps_per_epoch < 1:
            raise ValueError(
                f"batch_size {cfg.batch_size} is larger than the {self.sampler.per_rank} samples per process "
                f"of a dataset of {len(self.dataset)}"
            )
        self.total_steps = cfg.max_steps if cfg.max_steps is not None else cfg.epochs * self.steps_per_epoch

        self.model = build_sfm_model(cfg, self.pm).to(self.device)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=cfg.lr)
        milestones = [e * self.steps_per_epoch for e in (cfg.lr_decay_epochs or [])]
        self.scheduler = torch.optim.lr_scheduler.MultiStepLR(self.optimizer, milestones, gamma=cfg.lr_gamma)
        self.scaler = torch.amp.GradScaler("cuda", enabled=cfg.amp)
        self.generator = torch.Generator(device=self.device).manual_seed(cfg.seed)
        self.loader_generator = torch.Generator()
        self.step = 0
        self.nonfinite_total = 0
        self.nonfinite_streak = 0
        if resume is not None:
            self.resume(resume)
        elif cfg.init is not None:
            self.initialise_from(Path(cfg.init))
        self.motion_reference = (load_motion_reference(cfg, self.pm).to(self.device)
                                 if cfg.motion_from is not None else None)
        self.ddp_model = wrap_ddp(self.model, self.device, self.world_size)

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict[str, Any]:
        """The checkpoint payload of the current step (see :mod:`~plnet_plugin.baseline.checkpoint`)."""
        epoch, position = divmod(self.step, self.steps_per_epoch)
        return {
            "step": self.step,
            "epoch": epoch,
            "config": self.cfg.to_dict(),
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "scaler": self.scaler.state_dict(),
            "rng": rng_state({"train": self.generator}),
            "sampler": {"epoch": epoch, "position": position * self.cfg.batch_size, "seed": self.cfg.seed},
            "plugins": plugin_names(self.pm),
            "nonfinite": {"total": self.nonfinite_total, "streak": self.nonfinite_streak},
        }

    def save(self, name: str = "last.pt") -> Path | None:
        """Write a checkpoint atomically on rank 0 (other ranks return None)."""
        if not self.is_main:
            return None
        return save_checkpoint(self.state(), self.ckpt_dir / name)

    def save_periodic(self) -> None:
        """Write ``last.pt`` and keep it as ``step_<N>.pt`` (a hard link: no second copy on disk
        until ``last.pt`` moves on); only the newest ``keep_checkpoints`` of those stay."""
        path = self.save()
        if path is None:
            return
        keep = self.ckpt_dir / f"step_{self.step:07d}.pt"
        keep.unlink(missing_ok=True)
        try:
            os.link(path, keep)
        except OSError:
            shutil.copy2(path, keep)
        prune_step_checkpoints(self.ckpt_dir, self.cfg.keep_checkpoints)

    def initialise_from(self, path: Path) -> None:
        """Fine-tuning (``--init``, ``--init-pose``): the weights of another run or framework
        (:mod:`~plnet_plugin.baseline.initialisation`); the optimiser, schedule, step and RNG
        states start fresh. Says where each network's weights came from on stderr."""
        for note in initialise(self.model, dataclasses.replace(self.cfg, init=str(path))):
            if self.is_main:
                print(f"init: {note}", file=sys.stderr)

    def resume(self, path: Path) -> None:
        """Continue from ``path``: weights, optimiser, scheduler, RNG states and data position.

        Raises:
            CheckpointError: missing/corrupt file, or a checkpoint of a different architecture.
        """
        ckpt = load_checkpoint(path, self.device, required=REQUIRED_KEYS)
        check_compatible(path, ckpt["config"], self.cfg)
        load_state(self.model, ckpt["model"], "model", path)
        try:
            self.optimizer.load_state_dict(ckpt["optimizer"])
            self.scheduler.load_state_dict(ckpt["scheduler"])
            if "scaler" in ckpt:
                self.scaler.load_state_dict(ckpt["scaler"])
        except (ValueError, KeyError, RuntimeError) as exc:
            raise CheckpointError(f"checkpoint {str(path)!r}: optimiser/scheduler state does not fit: {exc}") from exc
        self.step = int(ckpt["step"])
        self.nonfinite_total = int(ckpt.get("nonfinite", {}).get("total", 0))
        self.nonfinite_streak = int(ckpt.get("nonfinite", {}).get("streak", 0))
        set_rng_state(ckpt["rng"], {"train": self.generator})

    # ------------------------------------------------------------------ one step
    def to_device(self, batch: dict[str, Any]) -> dict[str, Any]:
        """Tensors to the training device, contiguous: a batch collated in the main process keeps the
        reader's memory layout (channels-last frames), one from a worker is contiguous, and the
        convolutions round differently on the two; this keeps runs identical for any num_workers.
        ``offsets`` stays on the host: the step reads it there (which frames the pose network pairs)."""
        on_device = {k for k, v in batch.items() if isinstance(v, torch.Tensor) and k != "offsets"}
        return {k: v.to(self.device, non_blocking=True).contiguous() if k in on_device else v for k, v in batch.items()}

    def compute_losses(self, batch: dict[str, Any]) -> tuple[torch.Tensor, dict[str, torch.Tensor], dict[int, dict]]:
        """Forward pass and loss terms of one device batch
        (:func:`~plnet_plugin.baseline.batch_losses.batch_losses`).

        Returns:
            ``(total, terms, outputs)``: the scalar loss, ``{name: term averaged over scales}``,
            and ``{scale: outputs dict}`` (see ``plnet_after_geometry``).
        """
        return batch_losses(self.ddp_model, batch, self.cfg, self.pm, self.step, self.motion_reference)

    def train_step(self, batch: dict[str, Any], log: bool = True) -> dict[str, float]:
        """One optimiser step on a CPU batch; returns the step's scalars.

        The step reads one tensor back to the host: the loss, its terms and whether the loss is
        finite on every rank, together (``loss``, ``loss/<term>``). Inside the forward pass the
        library's value checks are off (:func:`~plnet_plugin.validation.value_checks`), since each
        would be a host sync; the loss's finiteness is what the step checks. With ``log`` (the
        trainer's logged steps) the scalars also hold ``nonfinite_skipped``, the pose errors against
        the data's camera poses (``pose/*``, ``pose_net/*``, with a pose network and ``pose_gt``),
        the direct alignment's ``pose_refine/failed`` (pairs whose alignment failed) and
        ``pose_refine/accepted`` (mean accepted steps per pair), and the step's target images and
        depths are kept on the host for ``plnet_log``.

        A non-finite loss leaves the weights, the optimiser state and the BatchNorm statistics as
        they were (the buffers are restored from a copy taken before the forward pass).

        Raises:
            NonFiniteLossError: ``max_nonfinite`` consecutive non-finite losses.
        """
        self.model.train()
        batch = self.to_device(batch)
        with value_checks(False):
            self.pm.hook.plnet_on_batch(batch=batch, config=self.cfg, generator=self.generator)
            self.optimizer.zero_grad(set_to_none=True)
            buffers = [b.detach().clone() for b in self.model.buffers()]
            total, terms, outputs = self.compute_losses(batch)
        values = torch.stack([total.detach().float(), *(v.detach().float() for v in terms.values())])
        finite = all_ranks_reduce(torch.isfinite(values[:1]).float(), self.world_size)
        host = torch.cat([finite, values]).tolist()  # the step's one device-to-host copy
        scalars = {"loss": host[1]} | {f"loss/{k}": v for k, v in zip(terms, host[2:])}
        if host[0] < 1:
            with torch.no_grad():
                for buffer, saved in zip(self.model.buffers(), buffers):
                    buffer.copy_(saved)
            self.nonfinite_total += 1
            self.nonfinite_streak += 1
            warnings.warn(
                f"step {self.step + 1}: non-finite loss ({', '.join(f'{k}={v}' for k, v in scalars.items())}); "
                f"step skipped ({self.nonfinite_streak} in a row, {self.nonfinite_total} in total)",
                RuntimeWarning,
                stacklevel=2,
            )
            if self.nonfinite_streak >= self.cfg.max_nonfinite:
                raise NonFiniteLossError(
                    f"{self.nonfinite_streak} consecutive non-finite losses (max_nonfinite={self.cfg.max_nonfinite}); "
                    "stopping. Lower the learning rate, check the data, or try without --amp."
                )
            with warnings.catch_warnings():  # the schedule follows the step count, skipped or not
                warnings.filterwarnings("ignore", message="Detected call of `lr_scheduler.step", category=UserWarning)
                self.scheduler.step()
        else:
            self.nonfinite_streak = 0
            consistency = [terms[name] for name in CONSISTENCY_TERMS if name in terms]
            if self.cfg.keep_depth_spread and consistency:
                first = outputs[self.cfg.scales[0]]
                removed = backward_keeping_spread(total, sum(consistency), first["depth"],
                                                  list(self.model.depth.parameters()), self.scaler.scale,
                                                  first.get("reference_depth") if self.cfg.spread_reference == "motion"
                                                  else None)
                if log:
                    scalars["spread_projection/removed"] = float(removed)
            else:
                self.scaler.scale(total).backward()
            self.scaler.step(self.optimizer)
            self.scaler.update()
            self.scheduler.step()
        self.step += 1
        if log:
            scalars.update(self._logged_scalars(batch, outputs[self.cfg.scales[0]]))
        return scalars

    def _logged_scalars(self, batch: dict[str, Any], first: dict[str, Any]) -> dict[str, float]:
        """What a logged step adds to the scalars (see :meth:`train_step`); keeps the images."""
        scalars = {"nonfinite_skipped": float(self.nonfinite_total)}
        if self.cfg.pose == "net" and "pose_gt" in batch:
            scalars.update(pose_scalars(batch["pose_gt"], first["poses"]))
            if "network_poses" in first:
                scalars.update(pose_scalars(batch["pose_gt"], first["network_poses"], prefix="pose_net"))
        if "alignment" in first:
            alignment = first["alignment"]
            scalars["pose_refine/failed"] = float(alignment.failed.sum())
            scalars["pose_refine/accepted"] = float(alignment.accepted.float().mean())
        self._last_images = {"color": batch["color"][:, 0].detach().cpu(), "depth": first["depth"].detach().cpu()}
        return scalars

    # ------------------------------------------------------------------ loop
    def make_loader(self, epoch: int, start_step: int) -> DataLoader:
        """The DataLoader of ``epoch`` starting at step ``start_step`` of that epoch."""
        self.sampler.set_epoch(epoch, start=start_step * self.cfg.batch_size)
        if hasattr(self.dataset, "set_epoch"):
            self.dataset.set_epoch(epoch)
        self.loader_generator.manual_seed(self.cfg.seed * 100003 + epoch)
        return DataLoader(
            self.dataset,
            batch_size=self.cfg.batch_size,
            sampler=self.sampler,
            drop_last=True,
            num_workers=self.cfg.num_workers,
            worker_init_fn=seed_worker,
            generator=self.loader_generator,
            pin_memory=self.device.type == "cuda",
        )

    def train(self) -> dict[str, Any]:
        """Run until ``total_steps``; returns a summary (final step, last scalars, run folder).

        Rank 0 writes ``<out>/config.yaml``, ``<out>/metrics.jsonl`` (one JSON object per logged
        step), TensorBoard events under ``<out>/tensorboard`` (``--tensorboard``), and checkpoints
        ``<out>/checkpoints/last.pt`` (every ``save_every`` steps and at the end) plus
        ``step_<N>.pt`` every ``save_every`` steps (hard links to that step's ``last.pt``; the
        newest ``keep_checkpoints`` are kept). With ``overwrite`` the previous run's files go first.

        Raises:
            TrainingInterrupted: SIGINT or SIGTERM; ``last.pt`` holds the last completed step.
            DataError: a batch could not be loaded; ``last.pt`` holds the last completed step.
            NonFiniteLossError: ``max_nonfinite`` consecutive non-finite losses.
        """
        cfg = self.cfg
        if self.is_main:
            if self.overwrite:
                clear_run_folder(self.out)
            truncate_metrics(self.out / "metrics.jsonl", self.step)
            self.out.mkdir(parents=True, exist_ok=True)
            remove_stale_temporaries(self.ckpt_dir)
            cfg.save(self.out / "config.yaml")
        self.overwrite = False  # from here on the folder holds this run
        log = RunLog(self.out, cfg.tensorboard, enabled=self.is_main)
        from tqdm import tqdm

        bar = tqdm(total=self.total_steps, initial=self.step, disable=not (cfg.progress and self.is_main),
                   dynamic_ncols=True, desc=f"train {cfg.method}")
        scalars: dict[str, float] = {}
        rate = None
        try:
            with StopSignals() as signals:
                while self.step < self.total_steps:
                    epoch, position = divmod(self.step, self.steps_per_epoch)
                    tic = time.perf_counter()
                    batches = iter(self.make_loader(epoch, position))
                    while self.step < self.total_steps:
                        fetch = time.perf_counter()
                        batch, failure = next_batch(batches)
                        waited = time.perf_counter() - fetch
                        signum, failed = agree_to_stop(signals.received, failure is not None, self.world_size,
                                                       self.device)
                        if signum or failed:  # save the completed steps (rank 0, the others waiting), then stop
                            self.save()
                            on_main_first(lambda: None)
                            raise stop_error(self.step, signum, failure)
                        if batch is None:
                            break
                        upcoming = self.step + 1
                        logged = self.is_main and (upcoming % cfg.log_every == 0 or upcoming >= self.total_steps)
                        scalars = self.train_step(batch, log=logged)
                        toc = time.perf_counter()  # images/s include data loading
                        images = cfg.batch_size * self.world_size / max(toc - tic, 1e-9)
                        tic = toc
                        rate = images if rate is None else 0.9 * rate + 0.1 * images
                        scalars.update(lr=self.scheduler.get_last_lr()[0], images_per_s=rate, epoch=float(epoch),
                                       step_s=toc - fetch, data_wait_s=waited)
                        bar.set_postfix({k.split("/")[-1]: f"{v:.4g}" for k, v in scalars.items() if k.startswith("loss")}
                                        | {"img/s": f"{rate:.1f}"}, refresh=False)
                        bar.update(1)
                        last = self.step >= self.total_steps
                        if self.is_main and (self.step % cfg.log_every == 0 or last):
                            log.write(self.step, scalars)
                            self.pm.hook.plnet_log(step=self.step, scalars=scalars, images=self._last_images, config=cfg)
                        if self.step % cfg.save_every == 0 and not last:
                            self.save_periodic()
            self.save()
        finally:
            bar.close()
            log.close()
        return {"step": self.step, "scalars": scalars, "out": str(self.out), "nonfinite_skipped": self.nonfinite_total}
