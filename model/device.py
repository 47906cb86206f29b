"""Where ViTAL runs: the torch device, torchrun's process group, mixed precision, RNG state.

- :func:`pick_device`: 'auto' -> cuda, then mps, then cpu; an unavailable explicit choice
  is a UsageError naming ``--device``.
- :class:`Distributed`: the torchrun environment (WORLD_SIZE > 1: DistributedDataParallel,
  NCCL on CUDA, gloo on CPU) or a single process; rank 0 is ``main``.
- :func:`autocast`: float16 autocast on CUDA when ``amp``, nothing elsewhere.
- :func:`rng_state` / :func:`set_rng_state`: the torch (and CUDA) generators, for
  checkpoints that resume exactly.
"""

from __future__ import annotations

import contextlib
import os
from typing import Any

import torch
import torch.distributed as dist
from artuga.core.errors import UsageError

DEVICES = ("auto", "cpu", "cuda", "mps")


def _mps_available() -> bool:
    return getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available()


def pick_device(name: str) -> torch.device:
    """'auto' -> cuda, then mps, then cpu; an unavailable explicit choice is a UsageError."""
    if name == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda")
        if _mps_available():
            return torch.device("mps")
        return torch.device("cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise UsageError("--device cuda: no CUDA device is available")
    if name == "mps" and not _mps_available():
        raise UsageError("--device mps: no MPS device is available")
    if name not in ("cpu", "cuda", "mps") and not name.startswith("cuda:"):
        raise UsageError(f"--device must be auto, cpu, cuda or mps, got {name!r}")
    return torch.device(name)


def autocast(device: torch.device, amp: bool) -> contextlib.AbstractContextManager[Any]:
    """float16 autocast on CUDA when ``amp``; a no-op context elsewhere."""
    if amp and device.type == "cuda":
        return torch.autocast("cuda", dtype=torch.float16)
    return contextlib.nullcontext()


class Distributed:
    """torchrun environment (WORLD_SIZE > 1) or a single process."""

    def __init__(self, device: torch.device) -> None:
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        self.enabled = self.world > 1
        self.device = device
        if self.enabled:
            if device.type == "cuda":
                self.device = torch.device("cuda", self.local_rank)
                torch.cuda.set_device(self.device)
            if not dist.is_initialized():
                dist.init_process_group("nccl" if device.type == "cuda" else "gloo")

    @property
    def main(self) -> bool:
        return self.rank == 0

    def broadcast(self, values: list[float]) -> list[float]:
        """Rank 0's ``values`` on every rank."""
        if not self.enabled:
            return values
        t = torch.tensor(values, dtype=torch.float64)
        if self.device.type == "cuda":
            t = t.to(self.device)
        dist.broadcast(t, 0)
        return [float(v) for v in t.cpu().tolist()]

    def all_sum(self, values: list[float]) -> list[float]:
        """Element-wise sum of ``values`` over every rank."""
        if not self.enabled:
            return values
        where = self.device if self.device.type == "cuda" else torch.device("cpu")
        t = torch.tensor(values, dtype=torch.float64, device=where)
        dist.all_reduce(t)
        return [float(v) for v in t.cpu().tolist()]

    def gather(self, values: list[float]) -> list[list[float]]:
        """Every rank's ``values``, indexed by rank (one all-reduce)."""
        if not self.enabled:
            return [values]
        k = len(values)
        flat = [0.0] * (k * self.world)
        flat[self.rank * k:(self.rank + 1) * k] = values
        flat = self.all_sum(flat)
        return [flat[r * k:(r + 1) * k] for r in range(self.world)]

    def wrap(self, model: torch.nn.Module) -> torch.nn.Module:
        """``model`` in DistributedDataParallel under torchrun, else itself."""
        if not self.enabled:
            return model
        ids = [self.device.index] if self.device.type == "cuda" else None
        return torch.nn.parallel.DistributedDataParallel(model, device_ids=ids)

    def barrier(self) -> None:
        if self.enabled:
            dist.barrier()

    def close(self) -> None:
        if self.enabled and dist.is_initialized():
            dist.destroy_process_group()


def rng_state(device: torch.device) -> dict[str, Any]:
    """{"torch": ByteTensor, "cuda": [ByteTensor, ...]} (cuda only on a CUDA device)."""
    state: dict[str, Any] = {"torch": torch.get_rng_state()}
    if device.type == "cuda":
        state["cuda"] = [s for s in torch.cuda.get_rng_state_all()]
    return state


def set_rng_state(state: dict[str, Any], device: torch.device) -> None:
    torch.set_rng_state(state["torch"])
    if device.type == "cuda" and state.get("cuda"):
        torch.cuda.set_rng_state_all(state["cuda"])
