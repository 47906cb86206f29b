"""torch's Adam and AdamW without the 2-3 s import of ``torch._dynamo`` that artuga never uses.

Importing ``torch._dynamo`` (torch's compiler) costs about as much as importing torch itself: 2.4 s
of CPU on a 2-core machine. Every process that trains a model (``artuga train``, ``land train``, a
pipeline's train stage) paid it, for nothing: artuga never calls ``torch.compile``. (Ranks under
torchrun still pay it: DistributedDataParallel's constructor imports it.) torch.optim imports it
in two places, both of which only matter while a frame is being compiled:

- ``Optimizer.step`` (through ``_use_grad_for_differentiable``) imports it to put a graph break
  around the update. :class:`Adam` and :class:`AdamW` are torch's classes with that step run
  under the same grad mode and without the break while ``torch._dynamo`` is not imported (nothing
  can be compiled then, so there is nothing to break); the update is torch's own function, so the
  weights and the optimizer's state_dict are the same bytes.
- torch wraps the optimizer's methods (``zero_grad``, ``state_dict``, ``load_state_dict``,
  ``add_param_group``) with ``torch._disable_dynamo``: on its first call, the wrapper imports
  ``torch._dynamo`` to build a "do not compile this" version of the method, and caches it on the
  method (``fn.__dynamo_disable``). :func:`skip_dynamo_import` fills that cache, before the first
  call, with a function that calls the method directly while ``torch._dynamo`` is not imported:
  with no compiler loaded, "disable" has nothing to disable.

Should ``torch._dynamo`` be imported later in the process (a program that uses artuga and compiles
a model of its own), both go back to torch's own behaviour at their next call.
"""

from __future__ import annotations

import functools
import inspect
import sys
from collections.abc import Callable
from typing import Any

import torch
import torch.optim.lr_scheduler

_CACHE = "__dynamo_disable"  # the attribute torch._compile._disable_dynamo caches on the method


def _disable_wrapper_code() -> Any:
    return torch._disable_dynamo(lambda: None).__code__


def _seed(inner: Callable[..., Any], wrapper_code: Any) -> bool:
    """Fill the cache of one ``torch._disable_dynamo`` wrapper; False when ``inner`` is none."""
    if getattr(inner, "__code__", None) is not wrapper_code or inner.__closure__ is None:
        return False
    cells = dict(zip(inner.__code__.co_freevars, (c.cell_contents for c in inner.__closure__), strict=True))
    fn, recursive = cells.get("fn"), cells.get("recursive", True)
    if fn is None or getattr(fn, _CACHE, None) is not None:
        return False

    @functools.wraps(fn)
    def direct(*args: Any, **kwargs: Any) -> Any:
        dynamo = sys.modules.get("torch._dynamo")
        if dynamo is None:  # nothing can be compiled: disabling is calling
            return fn(*args, **kwargs)
        real = dynamo.disable(fn, recursive, wrapping=False)  # what torch's wrapper would have built
        setattr(fn, _CACHE, real)
        return real(*args, **kwargs)

    setattr(fn, _CACHE, direct)
    return True


def skip_dynamo_import() -> int:
    """Seed the ``torch._disable_dynamo`` wrappers of torch.optim (optimizers and LR schedulers)
    whose cache is empty, unless ``torch._dynamo`` is already imported. Returns how many were seeded
    (0 from the second call on: a filled cache is left as it is)."""
    if "torch._dynamo" in sys.modules:
        return 0
    code = _disable_wrapper_code()
    owners: list[Any] = [torch.optim.Optimizer, *torch.optim.Optimizer.__subclasses__(),
                         torch.optim.lr_scheduler.LRScheduler, torch.optim.lr_scheduler.ReduceLROnPlateau]
    return sum(_seed(member, code) for owner in owners for member in vars(owner).values())


_ADAM_STEP = torch.optim.Adam.step  # torch's step: the update under its grad mode, graph breaks around it
_ADAM_UPDATE = inspect.unwrap(_ADAM_STEP)  # the update alone (Adam.step before its decorator)


def _step(self: torch.optim.Adam, closure: Callable[[], Any] | None = None) -> Any:
    if "torch._dynamo" in sys.modules:  # a compiler is loaded in this process: torch's own step
        return _ADAM_STEP(self, closure)
    before = torch.is_grad_enabled()
    torch.set_grad_enabled(self.defaults["differentiable"])
    try:
        return _ADAM_UPDATE(self, closure)
    finally:
        torch.set_grad_enabled(before)


class _WithoutCompilerImport:
    """Mixed into a torch.optim class ahead of it: its step does not import ``torch._dynamo``."""

    step = _step

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        skip_dynamo_import()
        super().__init__(*args, **kwargs)


class Adam(_WithoutCompilerImport, torch.optim.Adam):
    """``torch.optim.Adam`` whose step does not import ``torch._dynamo`` (the same update)."""


class AdamW(_WithoutCompilerImport, torch.optim.AdamW):
    """``torch.optim.AdamW`` whose step does not import ``torch._dynamo`` (the same update)."""
