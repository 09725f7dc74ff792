"""A training loader that resumes mid-epoch: after a kill, only the batches since the last checkpoint repeat.

Lightning stores a loader's `state_dict()` in every checkpoint and hands it back through `load_state_dict()`
when a run resumes (the `_Stateful` protocol). The sampler is a DistributedSampler, so Lightning keeps it
under DDP instead of wrapping it, and its order is a pure function of (seed, epoch).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import torch.distributed as dist
from torch.utils.data import DataLoader, Dataset, DistributedSampler


class ResumableSampler(DistributedSampler):
    """Seeded per-epoch shuffle (per rank under DDP) that can start part-way into an epoch."""

    def __init__(self, dataset: Dataset, seed: int, shuffle: bool = True) -> None:
        ddp = dist.is_available() and dist.is_initialized()
        super().__init__(
            dataset,
            num_replicas=dist.get_world_size() if ddp else 1,
            rank=dist.get_rank() if ddp else 0,
            shuffle=shuffle,
            seed=seed,
            drop_last=True,
        )
        self.resume_at: tuple[int, int] | None = None  # (epoch, samples of this rank already trained on)

    def __iter__(self) -> Iterator[int]:
        order = list(super().__iter__())
        if self.resume_at is not None and self.resume_at[0] == self.epoch:
            order = order[self.resume_at[1] :]
        self.resume_at = None
        return iter(order)


class ResumableLoader(DataLoader):
    """DataLoader whose state is (epoch, batches done), read from the trainer's own progress counters."""

    def __init__(self, *args, progress: Callable[[], tuple[int, int]], **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._progress = progress

    def state_dict(self) -> dict[str, int]:
        epoch, batches = self._progress()
        return {"epoch": epoch, "batches": batches}

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.sampler.resume_at = (int(state["epoch"]), int(state["batches"]) * int(self.batch_size))
