"""The training data order: a seeded permutation per epoch, sharded over DDP ranks, restartable mid-epoch."""

from __future__ import annotations

import math
import random
from collections.abc import Iterator

import numpy as np
import torch
from torch.utils.data import Sampler


class ResumableSampler(Sampler[int]):
    """A seeded permutation per epoch, sharded over ranks, that can start mid-epoch.

    Args:
        length: dataset size.
        seed: base seed; epoch e uses ``torch.Generator().manual_seed(seed + e)``.
        rank, world_size: DDP shard (rank r takes positions r, r + world_size, ... of the
            permutation, padded by wrapping so every rank has the same number of samples).
        shuffle: permute (True) or keep the dataset order.

    ``set_epoch(epoch, start=k)`` makes the next iteration yield the shard from position ``k``
    (in samples) on, which is how a resumed run continues its epoch.

    Example:
        >>> s = ResumableSampler(6, seed=0)
        >>> s.set_epoch(0); full = list(s)
        >>> s.set_epoch(0, start=2); list(s) == full[2:]
        True
    """

    def __init__(self, length: int, seed: int = 0, rank: int = 0, world_size: int = 1, shuffle: bool = True):
        if length < 1:
            raise ValueError(f"the dataset is empty (length {length})")
        if not 0 <= rank < world_size:
            raise ValueError(f"need 0 <= rank < world_size, got rank={rank}, world_size={world_size}")
        self.length, self.seed, self.rank, self.world_size, self.shuffle = length, seed, rank, world_size, shuffle
        self.epoch, self.start = 0, 0
        self.per_rank = math.ceil(length / world_size)

    def set_epoch(self, epoch: int, start: int = 0) -> None:
        self.epoch, self.start = int(epoch), int(start)

    def indices(self) -> list[int]:
        """This rank's indices of the current epoch, from position 0."""
        if self.shuffle:
            order = torch.randperm(self.length, generator=torch.Generator().manual_seed(self.seed + self.epoch))
        else:
            order = torch.arange(self.length)
        total = self.per_rank * self.world_size
        order = torch.cat([order, order[: total - self.length]]) if total > self.length else order
        return order[self.rank :: self.world_size].tolist()

    def __iter__(self) -> Iterator[int]:
        return iter(self.indices()[self.start :])

    def __len__(self) -> int:
        return self.per_rank - self.start


def seed_worker(worker_id: int) -> None:
    """``worker_init_fn`` of the training DataLoader: numpy's and Python's RNGs from the worker's torch seed."""
    seed = torch.initial_seed() % 2**32
    np.random.seed(seed)
    random.seed(seed)
