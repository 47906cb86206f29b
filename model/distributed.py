"""Training on several ranks (torchrun) as one process at the global batch (docs/model.md#several-machines).

Under torchrun each optimizer step is one *global batch* of ``batch x WORLD_SIZE`` images, the
very batch one process at ``--batch batch x WORLD_SIZE`` draws, split into contiguous
per-rank shares:

- :class:`RankBatches` / :func:`rank_loader`: every rank draws the single-process loader's
  permutation of the epoch (the same ``RandomSampler`` on the same generator, batched without
  drop_last) and takes its contiguous share of each global batch (:func:`share_bounds`); a
  rank may get an empty share of the last, partial batch (:class:`ShareCollate`).
- :class:`SyncedBatchNorm2d`: BatchNorm2d whose training-mode statistics are those of the
  global batch (sum, sum of squares and count all-reduced, differentiably); the same
  parameters, buffers and state_dict keys as ``nn.BatchNorm2d``, so checkpoints load anywhere.
- :class:`GlobalDropout`: nn.Dropout that draws the mask of the whole global batch, as one
  process does, and keeps its share's rows, so every rank's torch RNG stays in step with
  the single-process one.
- :class:`StepShare`: where this rank's share lies in the current global batch, and the
  batch's positive count (the normalisers of ``artuga.model.losses.detection_loss_share``).

:func:`prepare_model` swaps a model's BatchNorm2d and Dropout modules for these in place,
keeping the Parameter and buffer objects (so an optimizer built before or after is the same).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch import Tensor, nn
from torch.utils.data import BatchSampler, DataLoader, Dataset, RandomSampler, Sampler
from torch.utils.data._utils.collate import default_collate


def share_bounds(size: int, world: int, rank: int) -> tuple[int, int]:
    """Rows [start, stop) of rank ``rank``'s share of a global batch of ``size``: contiguous, the
    first ``size % world`` ranks one row more (the shares of a batch smaller than ``world``
    include empty ones)."""
    q, r = divmod(size, world)
    start = rank * q + min(rank, r)
    return start, start + q + (1 if rank < r else 0)


class RankBatches(Sampler[list[int]]):
    """This rank's contiguous share of each global batch of ``batches``."""

    def __init__(self, batches: Sampler[list[int]], world: int, rank: int) -> None:
        self.batches, self.world, self.rank = batches, world, rank

    def __iter__(self) -> Iterator[list[int]]:
        for batch in self.batches:
            start, stop = share_bounds(len(batch), self.world, self.rank)
            yield batch[start:stop]

    def __len__(self) -> int:
        return len(self.batches)  # type: ignore[arg-type]


class ShareCollate:
    """``default_collate``; an empty share becomes zero-length tensors shaped like one item's."""

    def __init__(self, dataset: Dataset) -> None:
        self.dataset = dataset

    def __call__(self, items: Sequence[Any]) -> Any:
        if items:
            return default_collate(items)
        return [t[:0] for t in default_collate([self.dataset[0]])]


def rank_loader(dataset: Dataset, batch: int, world: int, rank: int, generator: torch.Generator,
                workers: int = 0, pin_memory: bool = False) -> DataLoader:
    """This rank's loader: global batches of ``batch * world`` from the single-process loader's
    permutation (``RandomSampler(dataset, generator=generator)``, the last batch partial), each
    split by :func:`share_bounds`. Every rank gets ``ceil(len(dataset) / (batch * world))`` steps."""
    batches = BatchSampler(RandomSampler(dataset, generator=generator), batch * world, drop_last=False)
    return DataLoader(dataset, batch_sampler=RankBatches(batches, world, rank), collate_fn=ShareCollate(dataset),
                      num_workers=workers, generator=generator, pin_memory=pin_memory, persistent_workers=False)


@dataclass
class StepShare:
    """This rank's rows [start, stop) of the current global batch of ``total`` images, of which
    ``positives`` are positive. ``total`` 0: no step set (the modules act as their plain kind)."""

    start: int = 0
    stop: int = 0
    total: int = 0
    positives: int = 0

    def update(self, counts: Sequence[float], positives: Sequence[float], rank: int) -> None:
        """Set from every rank's share size and positive count (indexed by rank)."""
        self.start = int(sum(counts[:rank]))
        self.stop = self.start + int(counts[rank])
        self.total = int(sum(counts))
        self.positives = int(sum(positives))


class _AllSum(torch.autograd.Function):
    """Sum over ranks; its gradient is the sum over ranks of the gradients (each rank's loss
    depends on the same sum)."""

    @staticmethod
    def forward(ctx: Any, t: Tensor) -> Tensor:
        t = t.clone()
        dist.all_reduce(t)
        return t

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> Tensor:
        grad = grad.clone()
        dist.all_reduce(grad)
        return grad


def _synced() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


class SyncedBatchNorm2d(nn.BatchNorm2d):
    """BatchNorm2d over the global batch in training mode under a process group of several
    ranks: (N, C, H, W) -> (N, C, H, W), N this rank's share (0 allowed). Per-channel sum and
    sum of squares (float64) and the count are all-reduced in one call, autograd-correct; the
    running statistics are updated as BatchNorm2d does (unbiased variance, momentum). Elsewhere
    (eval, one process) it is BatchNorm2d."""

    def forward(self, x: Tensor) -> Tensor:
        if not (self.training and _synced()):
            return super().forward(x)
        self._check_input_dim(x)
        c = x.shape[1]
        xd = x.double()
        count = torch.full((1,), float(x.shape[0] * x.shape[2] * x.shape[3]), dtype=torch.float64,
                           device=x.device)
        sums = _AllSum.apply(torch.cat([xd.sum((0, 2, 3)), xd.square().sum((0, 2, 3)), count]))
        n = sums[-1].detach()  # a tensor: no host sync
        mean = sums[:c] / n
        var = (sums[c:2 * c] / n - mean.square()).clamp_min(0.0)
        if self.track_running_stats and self.running_mean is not None and self.running_var is not None:
            with torch.no_grad():
                self.num_batches_tracked.add_(1)  # type: ignore[union-attr]
                m = self.momentum if self.momentum is not None else 1.0 / float(self.num_batches_tracked)
                unbiased = var * (n / (n - 1).clamp_min(1.0))
                self.running_mean.mul_(1 - m).add_(mean.to(self.running_mean.dtype), alpha=m)
                self.running_var.mul_(1 - m).add_(unbiased.to(self.running_var.dtype), alpha=m)
        invstd = (var + self.eps).rsqrt().to(x.dtype)
        y = (x - mean.to(x.dtype)[None, :, None, None]) * invstd[None, :, None, None]
        if self.affine:
            y = y * self.weight[None, :, None, None] + self.bias[None, :, None, None]
        return y


class GlobalDropout(nn.Dropout):
    """nn.Dropout of a share of the global batch: (n, ...) -> (n, ...). Draws the mask of the
    whole (``share.total``, ...) batch with the one-process call and keeps rows [start, stop),
    so a rank's output and its RNG stream are the single process's (bitwise on CPU)."""

    def __init__(self, p: float, share: StepShare) -> None:
        super().__init__(p)
        self.share = share

    def forward(self, x: Tensor) -> Tensor:
        s = self.share
        if not self.training or self.p == 0 or s.total == 0:
            return super().forward(x)
        noise = F.dropout(x.new_ones((s.total, *x.shape[1:])), self.p, True)
        return x * noise[s.start:s.stop]


def _swap(parent: nn.Module, name: str, old: nn.Module, new: nn.Module) -> None:
    new.train(old.training)
    setattr(parent, name, new)


def prepare_model(model: nn.Module, share: StepShare) -> nn.Module:
    """Swap ``model``'s BatchNorm2d for SyncedBatchNorm2d and its Dropout for GlobalDropout (reading
    ``share``), in place, keeping the Parameter and buffer objects; returns ``model``."""
    for parent in list(model.modules()):
        for name, child in list(parent.named_children()):
            if type(child) is nn.BatchNorm2d:
                bn = SyncedBatchNorm2d(child.num_features, child.eps, child.momentum, child.affine,
                                       child.track_running_stats)
                for key in ("weight", "bias"):
                    setattr(bn, key, getattr(child, key))
                for key in ("running_mean", "running_var", "num_batches_tracked"):
                    bn.register_buffer(key, getattr(child, key))
                _swap(parent, name, child, bn)
            elif type(child) is nn.Dropout and not child.inplace:
                _swap(parent, name, child, GlobalDropout(child.p, share))
    return model
