"""Where the training runs: the device, and the DDP process group under ``torchrun``.

``torchrun`` sets ``WORLD_SIZE``, ``RANK`` and ``LOCAL_RANK``; without them the run is one
process (world size 1, rank 0).
"""

from __future__ import annotations

import os

import torch
import torch.distributed as dist


def resolve_device(name: str) -> torch.device:
    """``auto`` -> the local CUDA device (``LOCAL_RANK`` under torchrun) when available, else CPU."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    device = torch.device(name)
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device {name!r} requested but CUDA is not available")
        if device.index is None:
            device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(device)
    return device


def init_distributed(device: torch.device) -> tuple[int, int]:
    """``(rank, world_size)`` of this process; joins the process group (NCCL on CUDA, else Gloo)
    when the world has more than one process and the group is not yet initialised."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    if world_size > 1 and not dist.is_initialized():
        backend = "nccl" if device.type == "cuda" else "gloo"
        dist.init_process_group(backend, device_id=device if device.type == "cuda" else None)
    return rank, world_size


def on_main_first(action) -> None:
    """Run ``action()`` on rank 0 only, the other ranks waiting until it is done (no-op wait
    without a process group)."""
    if not dist.is_initialized() or dist.get_rank() == 0:
        action()
    if dist.is_initialized():
        dist.barrier()


def wrap_ddp(model: torch.nn.Module, device: torch.device, world_size: int) -> torch.nn.Module:
    """``model`` in DistributedDataParallel when ``world_size > 1``, else ``model`` itself."""
    if world_size == 1:
        return model
    return torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)


def all_ranks_reduce(value: torch.Tensor, world_size: int, op: str = "min") -> torch.Tensor:
    """``value`` reduced to its ``"min"`` or ``"max"`` over the ranks, in place (unchanged in a
    one-process run)."""
    if world_size > 1:
        dist.all_reduce(value, op={"min": dist.ReduceOp.MIN, "max": dist.ReduceOp.MAX}[op])
    return value
