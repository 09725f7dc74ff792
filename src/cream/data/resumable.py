"""A training loader that resumes mid-epoch: after a kill, only the batches since the last checkpoint repeat.

Lightning stores a loader's `state_dict()` in every checkpoint and hands it back through `load_state_dict()`
when a run resumes (the `_Stateful` protocol). The sampler is a DistributedSampler, so Lightning keeps it
under DDP instead of wrapping it, and its order is a pure function of (seed, epoch).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, Dataset, DistributedSampler


class ResumableSampler(DistributedSampler):
    """Seeded per-epoch shuffle (per rank under DDP) that can start part-way into an epoch.

    `pool` gives the indices the current epoch reads (a stage may read only the labelled frames) and
    `samples` fixes the frames per rank and epoch, drawn through fresh shuffles of the pool (so regimes
    reading pools of different sizes take the same number of steps); both are a function of (seed, epoch),
    the epoch being the trainer's (`epoch`), so __len__ and __iter__ always agree.
    """

    def __init__(
        self,
        dataset: Dataset,
        *,
        seed: int,
        shuffle: bool = True,
        pool: Callable[[], list[int]] | None = None,
        samples: int | None = None,
        epoch: Callable[[], int] | None = None,
    ) -> None:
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
        self.pool, self.samples, self._epoch = pool, samples, epoch

    @property
    def custom(self) -> bool:
        return self.pool is not None or self.samples is not None

    def __len__(self) -> int:
        if not self.custom:
            return super().__len__()
        return self.samples if self.samples else len(self.pool()) // self.num_replicas

    def current_epoch(self) -> int:
        return self._epoch() if self.custom and self._epoch is not None else self.epoch

    def _draw(self, pool: torch.Tensor, epoch: int, skip: int) -> Iterator[int]:
        """This rank's indices of the epoch, from its `skip`-th on: position p of the epoch's sequence (fresh
        shuffles of the pool, one after another) goes to rank p % num_replicas. Drawn one shuffle at a time,
        so memory is one pool's whatever `samples` is (steps_per_epoch=10**9 once built a list of billions);
        the order is the one a whole list gave, so a resumed run repeats none and skips none."""
        size, step = len(pool), self.num_replicas
        end = len(self) * step
        if size == 0:
            return
        g = torch.Generator().manual_seed(self.seed + epoch)
        p = self.rank + skip * step  # the next position this rank yields
        for start in range(0, end, size):
            part = pool[torch.randperm(size, generator=g)] if self.shuffle else pool  # keeps g in step
            stop = min(start + size, end)
            if p >= stop:
                continue
            yield from part[p - start : stop - start : step].tolist()
            p += -(-(stop - p) // step) * step

    def __iter__(self) -> Iterator[int]:
        skip = 0
        if self.resume_at is not None and self.resume_at[0] == self.current_epoch():
            skip = self.resume_at[1]
        self.resume_at = None
        if not self.custom:
            return iter(list(super().__iter__())[skip:])
        pool = torch.tensor(self.pool() if self.pool is not None else range(len(self.dataset)))
        return self._draw(pool, self.current_epoch(), skip)  # the pool and epoch as they are now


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
