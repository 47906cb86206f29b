"""artuga's Adam and AdamW (artuga.model.optim): torch's update to the bit, without importing
torch's compiler; torch's own behaviour once a compiler is loaded."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch
from artuga.model.optim import Adam, AdamW
from torch import nn


def _train(optimizer_class, steps: int = 5, **kwargs) -> tuple[dict, dict]:
    torch.manual_seed(0)
    model = nn.Sequential(nn.Linear(6, 8), nn.ReLU(), nn.Linear(8, 2))
    opt = optimizer_class(model.parameters(), lr=1e-2, **kwargs)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda e: 0.5 ** e)
    x, y = torch.randn(16, 6), torch.randn(16, 2)
    for _ in range(steps):
        opt.zero_grad()
        loss = nn.functional.mse_loss(model(x), y)
        loss.backward()
        opt.step()
        sched.step()
    return model.state_dict(), opt.state_dict()


@pytest.mark.parametrize(("ours", "theirs", "kwargs"), [
    (AdamW, torch.optim.AdamW, {"betas": (0.9, 0.999), "eps": 1e-8, "weight_decay": 0.01}),
    (Adam, torch.optim.Adam, {}),
])
def test_the_same_weights_and_state_as_torch(ours, theirs, kwargs):
    w_ours, s_ours = _train(ours, **kwargs)
    w_torch, s_torch = _train(theirs, **kwargs)
    for k in w_torch:
        assert torch.equal(w_ours[k], w_torch[k]), k
    assert s_ours["param_groups"] == s_torch["param_groups"]
    for i, state in s_torch["state"].items():
        for k, v in state.items():
            assert torch.equal(s_ours["state"][i][k], v), (i, k)


def test_a_state_dict_loads_into_either():
    _, state = _train(AdamW)
    model = nn.Sequential(nn.Linear(6, 8), nn.ReLU(), nn.Linear(8, 2))
    torch.optim.AdamW(model.parameters()).load_state_dict(state)
    AdamW(model.parameters()).load_state_dict(state)


def test_grad_mode_is_kept_around_the_step():
    model = nn.Linear(2, 1)
    opt = AdamW(model.parameters())
    model(torch.ones(1, 2)).sum().backward()
    opt.step()
    assert torch.is_grad_enabled()
    with torch.no_grad():
        opt.step()
        assert not torch.is_grad_enabled()


_PROGRAM = """
import sys
import torch
from torch import nn
from artuga.model.optim import AdamW


def train():
    torch.manual_seed(0)
    model = nn.Linear(3, 1)
    opt = AdamW(model.parameters(), lr=0.1)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt)
    for _ in range(3):
        opt.zero_grad()
        model(torch.ones(4, 3)).pow(2).sum().backward()
        opt.step()
        sched.step(1.0)
    opt.load_state_dict(opt.state_dict())
    return "torch._dynamo" in sys.modules, model.weight.detach().clone()


loaded, weights = train()
import torch._dynamo  # a program that compiles a model of its own: torch's own step and wrappers
loaded_after, same = train()
print(loaded, loaded_after, torch.equal(weights, same))
"""


def test_training_does_not_import_the_compiler_and_a_loaded_compiler_changes_nothing():
    done = subprocess.run([sys.executable, "-c", _PROGRAM], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-1500:]
    # zero_grad, step, state_dict, load_state_dict and the scheduler did not load torch._dynamo
    assert done.stdout.split() == ["False", "True", "True"]
