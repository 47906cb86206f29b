"""Speed and size of ViTAL against a ViT-B/16 baseline, side by side in one run.

ViTAL is timed in its inference form (:func:`artuga.model.vital_fused.fuse_for_inference`,
what ``artuga predict``, ``eval`` and ``export`` run); its parameters are the trained
module's. Per model (``vital``, ``vit_b16``): parameters; GFLOPs of one 3x160x160 forward (FLOPs =
2 x multiply-adds, ``torch.utils.flop_counter.FlopCounterMode`` with the math attention
kernel so attention matmuls are counted); PyTorch eager ``latency_ms`` (batch 1, median
after warm-up) and ``throughput_ips`` (batch 16); the same in ONNX Runtime
(``onnx_latency_ms``, ``onnx_throughput_ips``); achieved GFLOP/s at batch 1. The machine:
a measured float32 matmul peak (GFLOP/s, best of several 1024^3 products) and thread count.
"""

from __future__ import annotations

import os
import platform
import statistics
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import torch
from artuga.model.options import BenchOptions
from artuga.model.vit_baseline import ViTB16
from artuga.model.vital import ViTAL, ViTALConfig, count_parameters, preset_config
from artuga.model.vital_fused import fuse_for_inference
from torch import nn


def count_gflops(model: nn.Module, size: int) -> float:
    """GFLOPs (2 x MACs) of one (1, 3, size, size) forward."""
    from torch.nn.attention import SDPBackend, sdpa_kernel
    from torch.utils.flop_counter import FlopCounterMode

    fast = torch.backends.mha.get_fastpath_enabled()
    torch.backends.mha.set_fastpath_enabled(False)
    try:
        with torch.no_grad(), sdpa_kernel(SDPBackend.MATH), FlopCounterMode(display=False) as fc:
            model(torch.rand(1, 3, size, size))
    finally:
        torch.backends.mha.set_fastpath_enabled(fast)
    return fc.get_total_flops() / 1e9


def _time(fn: Any, warmup: int, runs: int) -> list[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


def matmul_peak_gflops(n: int = 1024, runs: int = 10) -> float:
    """Best float32 (n x n) @ (n x n) rate of this machine, GFLOP/s."""
    a = torch.rand(n, n)
    b = torch.rand(n, n)
    ts = _time(lambda: a @ b, 2, runs)
    return 2 * n**3 / min(ts) / 1e9


def bench_model(name: str, model: nn.Module, size: int, runs: int = 20, batch: int = 16,
                batch_runs: int = 3, onnx: bool = True, threads: int | None = None,
                warmup: int = 3) -> dict[str, Any]:
    # the model's own size and FLOPs: the inference form computes the same function with fewer
    # multiplications (Winograd), so its count would flatter the achieved GFLOP/s
    res: dict[str, Any] = {"parameters": count_parameters(model),
                           "gflops": round(count_gflops(model, size), 4), "input": [3, size, size]}
    model = fuse_for_inference(model)
    x1 = torch.rand(1, 3, size, size)
    xb = torch.rand(batch, 3, size, size)
    with torch.inference_mode():
        lat = _time(lambda: model(x1), warmup, runs)
        thr = _time(lambda: model(xb), min(warmup, 1), batch_runs)
    res["latency_ms"] = round(statistics.median(lat) * 1000, 3)
    res["throughput_ips"] = round(batch / statistics.median(thr), 3)
    res["achieved_gflops_per_s"] = round(res["gflops"] / statistics.median(lat), 2)
    if onnx:
        import onnxruntime as ort

        with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            path = Path(tmp) / f"{name}.onnx"
            torch.onnx.export(model, (x1,), str(path), input_names=["images"], opset_version=17,
                              dynamic_axes={"images": {0: "batch"}}, dynamo=False)
            opts = ort.SessionOptions()
            if threads:
                opts.intra_op_num_threads = threads
            sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
            a1, ab = x1.numpy(), xb.numpy()
            olat = _time(lambda: sess.run(None, {"images": a1}), warmup, runs)
            othr = _time(lambda: sess.run(None, {"images": ab}), min(warmup, 1), batch_runs)
        res["onnx_latency_ms"] = round(statistics.median(olat) * 1000, 3)
        res["onnx_throughput_ips"] = round(batch / statistics.median(othr), 3)
    return res


ONNX_KEYS = ("onnx_latency_ms", "onnx_throughput_ips")


def missing_onnx_runtime() -> str | None:
    """Why ONNX Runtime cannot be timed here (the package that will not import), or None."""
    for name in ("onnxruntime", "onnx"):
        try:
            __import__(name)
        except ImportError as exc:
            return f"{name} cannot be imported ({type(exc).__name__}; pip install {name})"
    return None


def run_bench(preset: str = BenchOptions.preset, runs: int = BenchOptions.runs,
              batch_runs: int = BenchOptions.batch_runs, onnx: bool = BenchOptions.onnx,
              config: ViTALConfig | None = None, include_baseline: bool = BenchOptions.include_baseline,
              warmup: int = BenchOptions.warmup, baseline_onnx: bool | None = None,
              threads: int | None = BenchOptions.threads) -> dict[str, Any]:
    """The ``artuga bench --json`` object: {"vital": {...}, "vit_b16": {...}, "machine": {...}, ...}."""
    if threads:
        torch.set_num_threads(threads)
    torch.manual_seed(0)
    cfg = config or preset_config(preset)
    out: dict[str, Any] = {"preset": cfg.preset}
    why = missing_onnx_runtime() if onnx else None
    if why is not None:  # time what can be timed; say what was left out
        onnx, baseline_onnx = False, False
        models = ["vital", "vit_b16"] if include_baseline else ["vital"]
        out["skipped"] = {"figures": [f"{m}.{k}" for m in models for k in ONNX_KEYS], "reason": why}
    out["vital"] = bench_model("vital", ViTAL(cfg), cfg.input_size, runs, 16, batch_runs, onnx, threads,
                               warmup=warmup)
    if include_baseline:
        vit_onnx = onnx if baseline_onnx is None else baseline_onnx
        out["vit_b16"] = bench_model("vit_b16", ViTB16(input_size=160), 160, runs, 16, batch_runs, vit_onnx,
                                     threads, warmup=warmup)
        ratio = out["vital"]["latency_ms"] / out["vit_b16"]["latency_ms"]
        out["latency_ratio_vital_over_vit_b16"] = round(ratio, 3)
    peak = matmul_peak_gflops()
    out["machine"] = {"matmul_peak_gflops_per_s": round(peak, 2), "torch_threads": torch.get_num_threads(),
                      "cpu_count": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                      "torch": torch.__version__, "device": "cpu"}
    for key in ("vital", "vit_b16"):
        if key in out:
            out[key]["fraction_of_peak"] = round(out[key]["achieved_gflops_per_s"] / peak, 4)
    return out
