"""`artuga train` on several ranks equals one process (docs/model.md#several-machines).

A tiny ViTAL trains for two epochs on 17 training images (global batches 8, 8, 1: the last
one leaves rank 1 an empty share) three ways: one process at ``--batch 8``; one node with two
processes at ``--batch 4`` (``--standalone --nproc-per-node 2``); two launchers with
``--nnodes 2 --node-rank 0|1 --nproc-per-node 1`` and a static rendezvous on 127.0.0.1
(gloo, CPU) into one run folder (as on shared storage).

- Two nodes x one process and one node x two processes: the same two ranks and shares, so
  the same weights (rtol 1e-5, atol 1e-6).
- Two ranks and one process: every weight within atol 1e-5, the validation predictions
  within 1e-5, results.csv's columns (not seconds) within rtol 1e-5. The one exception is
  the attention's key bias (the middle third of each ``qkv.bias``): the softmax does not
  depend on it, its gradient is zero up to rounding, and AdamW turns rounding into steps of
  up to the learning rate; so it is compared through the predictions only.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from artuga.model.checkpoint import config_of, load_checkpoint
from artuga.model.data import FusedDataset
from artuga.model.inference import forward
from artuga.model.vit_plain import build_model
from model_fixtures import make_fused_dataset

pytestmark = pytest.mark.slow  # real torchrun launchers and process groups

SMALL = ["--preset", "tiny", "--image-size", "32", "--widths", "4,8,16", "--embed-dim", "16", "--depth", "1",
         "--heads", "2", "--epochs", "2", "--threads", "1", "--device", "cpu", "--seed", "3", "--quiet"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}
ATOL = 1e-5


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _torchrun(*launcher: str) -> list[str]:
    return [sys.executable, "-m", "torch.distributed.run", *launcher, "-m", "artuga", "train"]


def _check(done: subprocess.CompletedProcess | tuple[int, str]) -> None:
    code, err = (done.returncode, done.stderr) if isinstance(done, subprocess.CompletedProcess) else done
    assert code == 0, err[-2000:]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """The three runs of one dataset: 'one' (1 x batch 8), 'one_node' (1 node x 2), 'two_nodes' (2 x 1)."""
    root = tmp_path_factory.mktemp("multinode")
    data = make_fused_dataset(root / "dataset", n=24, size=48, seed=4)
    out = {name: root / name for name in ("one", "one_node", "two_nodes")}
    common = ["--data", str(data), *SMALL]
    _check(subprocess.run([sys.executable, "-m", "artuga", "train", *common, "--batch", "8", "--out",
                           str(out["one"])], capture_output=True, text=True, env=ENV, timeout=300))
    _check(subprocess.run([*_torchrun("--standalone", "--nproc-per-node", "2"), *common, "--batch", "4",
                           "--out", str(out["one_node"])], capture_output=True, text=True, env=ENV, timeout=300))
    port = str(_free_port())
    launchers = [subprocess.Popen([*_torchrun("--nnodes", "2", "--node-rank", str(rank), "--nproc-per-node", "1",
                                              "--master-addr", "127.0.0.1", "--master-port", port),
                                   *common, "--batch", "4", "--out", str(out["two_nodes"])],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
                 for rank in (0, 1)]
    try:
        results = [p.communicate(timeout=300) for p in launchers]
    finally:
        for p in launchers:
            if p.poll() is None:
                p.kill()
                p.wait()
    for p, (_, err) in zip(launchers, results, strict=True):
        _check((p.returncode, err))
    out["data"] = data
    return out


def _weights(run: Path) -> dict[str, torch.Tensor]:
    return torch.load(run / "last.pt", weights_only=True)["model"]


def _key_bias(name: str, t: torch.Tensor) -> torch.Tensor:
    """``t`` with the key third of a ``qkv.bias`` zeroed (no output depends on it)."""
    if not name.endswith("qkv.bias"):
        return t
    t = t.clone()
    d = t.shape[0] // 3
    t[d:2 * d] = 0
    return t


def _predictions(run: Path, data: Path) -> np.ndarray:
    ckpt = load_checkpoint(run / "last.pt", "cpu")
    model = build_model(config_of(ckpt))
    model.load_state_dict(ckpt["model"])
    val = FusedDataset(data, "val", model.config.input_size)
    obj, box = forward(model, val.images, torch.device("cpu"))
    return np.concatenate([obj.numpy()[:, None], box.numpy()], axis=1)


def test_two_nodes_one_process_each_train_as_one_node_with_two(runs):
    a, b = _weights(runs["one_node"]), _weights(runs["two_nodes"])
    assert a.keys() == b.keys()
    for k in a:
        assert torch.allclose(a[k].float(), b[k].float(), rtol=1e-5, atol=1e-6), k
    for name in ("one_node", "two_nodes"):  # rank 0 wrote the one run folder: two epochs, a row each
        assert torch.load(runs[name] / "last.pt", weights_only=True)["epoch"] == 2, name
        assert len(pd.read_csv(runs[name] / "results.csv")) == 2, name


@pytest.mark.parametrize("ranks", ["one_node", "two_nodes"])
def test_two_ranks_at_batch_4_train_as_one_process_at_batch_8(runs, ranks):
    one, many = _weights(runs["one"]), _weights(runs[ranks])
    assert one.keys() == many.keys()  # plain BatchNorm2d keys and running statistics: the same checkpoints
    for k in one:
        assert one[k].dtype == many[k].dtype, k
        a, b = _key_bias(k, one[k].float()), _key_bias(k, many[k].float())
        assert torch.allclose(a, b, rtol=0, atol=ATOL), (k, (a - b).abs().max().item())
    np.testing.assert_allclose(_predictions(runs[ranks], runs["data"]), _predictions(runs["one"], runs["data"]),
                               rtol=0, atol=ATOL)
    rows = [pd.read_csv(runs[name] / "results.csv").drop(columns="seconds") for name in ("one", ranks)]
    assert list(rows[0].columns) == list(rows[1].columns) and len(rows[0]) == 2
    np.testing.assert_allclose(rows[1].to_numpy(float), rows[0].to_numpy(float), rtol=1e-5, atol=1e-7)
