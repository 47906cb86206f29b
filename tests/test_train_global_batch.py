"""The pieces that make several torchrun ranks train as one process (artuga.model.distributed).

Unit tier: the per-rank shares of the single-process loader's batches, the empty share, the
loss shares summing to the batch loss (value and gradient), the module swap keeping the
checkpoint's keys and the optimizer's Parameters, and GlobalDropout drawing one process's
mask. Slow tier: SyncedBatchNorm2d in two real gloo processes (torchrun) against
BatchNorm2d over the whole batch: outputs, input and parameter gradients, running statistics.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest
import torch
from artuga.model.distributed import (
    GlobalDropout,
    ShareCollate,
    StepShare,
    SyncedBatchNorm2d,
    prepare_model,
    rank_loader,
    share_bounds,
)
from artuga.model.losses import detection_loss, detection_loss_share
from artuga.model.vital import build_model, preset_config
from torch import nn
from torch.utils.data import DataLoader, Dataset, RandomSampler


class Items(Dataset):
    """n items shaped like FusedDataset's: (image (3, 4, 4), objectness, box (4,), index)."""

    def __init__(self, n: int) -> None:
        self.n = n

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int):
        return torch.full((3, 4, 4), float(i)), torch.tensor(float(i % 3 == 0)), torch.full((4,), i / 100), i


def _indices(loader: DataLoader) -> list[list[int]]:
    return [batch[3].tolist() for batch in loader]


def test_shares_are_contiguous_and_differ_by_at_most_one():
    for size in range(0, 12):
        for world in (1, 2, 3, 4):
            bounds = [share_bounds(size, world, r) for r in range(world)]
            assert bounds[0][0] == 0 and bounds[-1][1] == size
            assert all(a[1] == b[0] for a, b in zip(bounds, bounds[1:], strict=False))
            sizes = [b - a for a, b in bounds]
            assert max(sizes) - min(sizes) <= 1 and sizes == sorted(sizes, reverse=True)
    assert [share_bounds(1, 2, r) for r in (0, 1)] == [(0, 1), (1, 1)]


@pytest.mark.parametrize(("n", "batch", "world"), [(17, 4, 2), (10, 3, 3), (5, 4, 2)])
def test_the_ranks_shares_of_each_step_make_the_single_process_batch(n, batch, world):
    ds = Items(n)

    def gen() -> torch.Generator:
        return torch.Generator().manual_seed(3 * 1_000_003 + 2)

    g = gen()
    single = _indices(DataLoader(ds, batch_size=batch * world, sampler=RandomSampler(ds, generator=g), generator=g))
    ranks = [_indices(rank_loader(ds, batch, world, r, gen())) for r in range(world)]
    assert all(len(r) == len(single) for r in ranks)  # every rank takes as many steps
    for k, expect in enumerate(single):
        assert sum((r[k] for r in ranks), []) == expect


def test_an_empty_share_collates_to_zero_length_tensors():
    x, obj, box, idx = ShareCollate(Items(3))([])
    assert x.shape == (0, 3, 4, 4) and obj.shape == (0,) and box.shape == (0, 4) and idx.shape == (0,)
    assert x.dtype == torch.float32


@pytest.mark.parametrize("cuts", [(0, 3, 8), (0, 8, 8), (0, 1, 8), (0, 5, 5, 8)])
def test_the_loss_shares_sum_to_the_batch_loss_and_its_gradient(cuts):
    torch.manual_seed(0)
    n = cuts[-1]
    obj = torch.randn(n, requires_grad=True)
    box = torch.rand(n, 4).sort(dim=1).values.requires_grad_()
    t_obj = torch.tensor([1.0, 0, 0, 1, 0, 0, 0, 1])[:n]
    t_box = torch.tensor([[0.1, 0.2, 0.5, 0.6]]).repeat(n, 1)
    whole = detection_loss(obj, box, t_obj, t_box, "ciou", 1.0, 2.0, 0.25)
    g_whole = torch.autograd.grad(whole.total, (obj, box))
    shares = [detection_loss_share(obj[a:b], box[a:b], t_obj[a:b], t_box[a:b], n, int(t_obj.sum()), "ciou", 1.0,
                                   2.0, 0.25) for a, b in zip(cuts, cuts[1:], strict=False)]
    for part in ("total", "obj", "box"):
        assert torch.allclose(sum(getattr(s, part) for s in shares), getattr(whole, part), atol=1e-7)
    g_shares = torch.autograd.grad(sum(s.total for s in shares), (obj, box))
    for a, b in zip(g_whole, g_shares, strict=True):
        assert torch.allclose(a, b, atol=1e-7)


def test_a_batch_without_positives_has_no_box_loss():
    obj, box = torch.randn(4, requires_grad=True), torch.rand(4, 4, requires_grad=True)
    part = detection_loss_share(obj, box, torch.zeros(4), torch.zeros(4, 4), 4, 0)
    assert float(part.box.detach()) == 0.0
    part.total.backward()
    assert box.grad is not None and not box.grad.any()


def test_prepare_model_keeps_the_checkpoint_and_the_parameters():
    torch.manual_seed(1)
    model = build_model(preset_config("tiny", input_size=16, widths=(2, 4, 8), embed_dim=4, depth=1, heads=2))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    params = list(model.parameters())
    buffers = list(model.buffers())
    prepare_model(model, StepShare())
    kinds = {type(m) for m in model.modules()}
    assert SyncedBatchNorm2d in kinds and GlobalDropout in kinds
    assert nn.BatchNorm2d not in kinds and nn.Dropout not in kinds  # subclasses only
    assert all(a is b for a, b in zip(params, model.parameters(), strict=True))
    assert all(a is b for a, b in zip(buffers, model.buffers(), strict=True))
    after = model.state_dict()
    assert list(after) == list(before) and all(torch.equal(before[k], after[k]) for k in before)
    plain = build_model(preset_config("tiny", input_size=16, widths=(2, 4, 8), embed_dim=4, depth=1, heads=2))
    plain.load_state_dict(after)  # loads into a model built anywhere


def test_global_dropout_draws_the_one_process_mask():
    x = torch.randn(5, 3, 7)
    torch.manual_seed(9)
    whole = nn.Dropout(0.3)(x)
    state = torch.get_rng_state()
    share = StepShare()
    drop = GlobalDropout(0.3, share)
    for start, stop in ((0, 2), (2, 5), (5, 5)):
        torch.manual_seed(9)
        share.update([start, stop - start, 5 - stop], [0, 0, 0], 1)
        assert torch.equal(drop(x[start:stop]), whole[start:stop])
        assert torch.equal(torch.get_rng_state(), state)  # the RNG moved as one process's did
    share.update([0], [0], 0)  # no step set: plain dropout
    torch.manual_seed(9)
    assert torch.equal(drop(x), whole)
    assert torch.equal(drop.eval()(x), x)


WORKER = """
import os, sys
import torch, torch.distributed as dist
from torch import nn
from artuga.model.distributed import SyncedBatchNorm2d, share_bounds

dist.init_process_group("gloo")
rank, world = dist.get_rank(), dist.get_world_size()
torch.manual_seed(0)
x = torch.randn(5, 3, 4, 4) * 3 + 1
up = torch.randn(5, 3, 4, 4)
ref = nn.BatchNorm2d(3)
with torch.no_grad():
    ref.weight.uniform_(0.5, 1.5)
    ref.bias.uniform_(-1, 1)
bn = SyncedBatchNorm2d(3)
bn.load_state_dict(ref.state_dict())
out = {}
for step, size in enumerate((5, 1)):  # the second batch leaves rank 1 an empty share
    a, b = share_bounds(size, world, rank)
    xs = x[:size].clone().requires_grad_()
    y = ref(xs)
    (y * up[:size]).sum().backward()
    mine = x[a:b].clone().requires_grad_()
    bn.weight.grad = bn.bias.grad = None
    z = bn(mine)
    (z * up[a:b]).sum().backward()
    for p in (bn.weight, bn.bias):
        dist.all_reduce(p.grad)
    out[step] = {"y": (z.detach(), y.detach()[a:b]), "dx": (mine.grad, xs.grad[a:b]),
                 "dw": (bn.weight.grad.clone(), ref.weight.grad.clone()),
                 "db": (bn.bias.grad.clone(), ref.bias.grad.clone()),
                 "mean": (bn.running_mean.clone(), ref.running_mean.clone()),
                 "var": (bn.running_var.clone(), ref.running_var.clone())}
    ref.weight.grad = ref.bias.grad = None
torch.save(out, os.path.join(sys.argv[1], f"rank{rank}.pt"))
dist.destroy_process_group()
"""


@pytest.mark.slow  # two real gloo processes
def test_synced_batchnorm_in_two_processes_is_batchnorm_over_the_global_batch(tmp_path):
    script = tmp_path / "worker.py"
    script.write_text(textwrap.dedent(WORKER))
    done = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
                           str(script), str(tmp_path)], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr[-2000:]
    for rank in (0, 1):
        got = torch.load(tmp_path / f"rank{rank}.pt", weights_only=True)
        for step in (0, 1):
            for what, (mine, ref) in got[step].items():
                assert mine.shape == ref.shape, (rank, step, what)
                assert torch.allclose(mine, ref, rtol=1e-5, atol=1e-5), (rank, step, what)
