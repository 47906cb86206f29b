"""The inference form of ViTAL (model/vital_fused.py) computes what the plain model computes."""

from __future__ import annotations

import warnings

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from artuga.model.bench import bench_model, count_gflops
from artuga.model.checkpoint import model_from_checkpoint, save_checkpoint
from artuga.model.export import export_onnx
from artuga.model.inference import Detector, forward
from artuga.model.vit_plain import PlainViT, build_model
from artuga.model.vital import ViTAL, ViTALInference, count_parameters, preset_config
from artuga.model.vital_fused import (
    FusedViTAL,
    fold_batchnorm,
    fuse_for_inference,
    winograd_conv3x3,
    winograd_weights,
)
from torch import nn

TOL = 1e-4  # max abs difference on logits and normalized boxes (float32 rounding of the folded weights)
SMALL = {"input_size": 32, "widths": (4, 8, 16), "embed_dim": 16, "depth": 1, "heads": 2}


def random_batchnorm(model: nn.Module, seed: int = 0) -> nn.Module:
    """Give every BatchNorm non-trivial affine parameters and running statistics."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, nn.BatchNorm2d):
                n = m.num_features
                m.weight.copy_(torch.rand(n, generator=g) + 0.5)
                m.bias.copy_(torch.rand(n, generator=g) - 0.5)
                m.running_mean.copy_(torch.rand(n, generator=g) - 0.5)
                m.running_var.copy_(torch.rand(n, generator=g) * 2 + 0.2)
    return model.eval()


def assert_same_outputs(a: tuple[torch.Tensor, torch.Tensor], b: tuple[torch.Tensor, torch.Tensor]) -> None:
    assert a[0].shape == b[0].shape and a[1].shape == b[1].shape
    assert (a[0] - b[0]).abs().max().item() <= TOL
    assert (a[1] - b[1]).abs().max().item() <= TOL


@pytest.fixture(scope="module")
def trained_checkpoint(tmp_path_factory):
    """A SMALL tiny ViTAL after a few AdamW steps in train mode (BatchNorm statistics moved), saved."""
    torch.manual_seed(3)
    config = preset_config("tiny", **SMALL)
    model = ViTAL(config).train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-2)
    x = torch.rand(8, 3, 32, 32)
    obj = torch.tensor([1.0, 0, 1, 0, 1, 1, 0, 1])
    box = torch.tensor([[0.2, 0.2, 0.6, 0.7]]).repeat(8, 1)
    for _ in range(4):
        logit, pred = model(x)
        loss = nn.functional.binary_cross_entropy_with_logits(logit, obj) + (pred - box).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    path = tmp_path_factory.mktemp("fused") / "tiny.pt"
    save_checkpoint(path, {"config": config.to_dict(), "channels": ["visual", "thermal", "lidar"],
                           "model": model.state_dict(), "epoch": 1})
    return path


def test_fold_batchnorm_equals_conv_then_bn():
    conv, bn = nn.Conv2d(3, 5, 3, 1, 1, bias=False), random_batchnorm(nn.BatchNorm2d(5))
    x = torch.rand(2, 3, 9, 9)
    w, b = fold_batchnorm(conv, bn)
    with torch.no_grad():
        torch.testing.assert_close(nn.functional.conv2d(x, w, b, padding=1), bn(conv(x)), atol=1e-5, rtol=0)


@pytest.mark.parametrize("channels_last", [True, False])
def test_winograd_conv_equals_the_direct_convolution(channels_last):
    g = torch.Generator().manual_seed(0)
    x = torch.randn(2, 3 * 6, 10, 12, generator=g)
    if channels_last:
        x = x.contiguous(memory_format=torch.channels_last)
    w = torch.randn(3 * 5, 6, 3, 3, generator=g)
    b = torch.randn(3 * 5, generator=g)
    got = winograd_conv3x3(x, winograd_weights(w), b)
    torch.testing.assert_close(got, nn.functional.conv2d(x, w, b, padding=1, groups=3), atol=1e-4, rtol=0)


@pytest.mark.parametrize(("grouped", "channels_last"), [(False, True), (True, True), (False, False)])
@pytest.mark.parametrize("winograd_min", [128, 1])  # default: none of these widths; 1: every ResBlock's conv2
@pytest.mark.parametrize("overrides", [SMALL, {**SMALL, "widths": (3, 5, 7), "input_size": 40}])
def test_fused_equals_plain_for_random_weights(overrides, winograd_min, grouped, channels_last):
    torch.manual_seed(1)
    plain = random_batchnorm(ViTAL(preset_config("tiny", **overrides)))
    fused = fuse_for_inference(plain, channels_last=channels_last, winograd_min=winograd_min, grouped=grouped)
    assert fused.fused_stems.winograd == [winograd_min == 1] * 3
    assert isinstance(fused, FusedViTAL) and not fused.training
    size = plain.config.input_size
    with torch.no_grad():
        for batch in (1, 3):
            x = torch.rand(batch, 3, size, size, generator=torch.Generator().manual_seed(batch))
            assert_same_outputs(fused(x), plain(x))


def test_fused_shares_the_encoder_and_is_inference_only():
    plain = ViTAL(preset_config("tiny", **SMALL)).eval()
    fused = fuse_for_inference(plain)
    assert fused.layers is plain.layers and fused.obj_head is plain.obj_head and fused.pos_embed is plain.pos_embed
    assert fuse_for_inference(fused) is fused  # fusing twice is a no-op
    with pytest.raises(RuntimeError, match="inference-only"):
        fused.train()


def test_plain_vit_control_is_left_as_it_is():
    model = build_model(preset_config("tiny-vit", input_size=32))
    assert isinstance(model, PlainViT)
    assert fuse_for_inference(model) is model and not model.training
    out = Detector.from_model(model).raw(np.zeros((1, 3, 32, 32), np.uint8))
    assert out[0].shape == (1,)


def test_plain_checkpoint_loads_and_runs_fused(trained_checkpoint):
    plain, _ = model_from_checkpoint(trained_checkpoint)
    det = Detector.load(trained_checkpoint, device="cpu", batch=4)
    assert isinstance(det.model, FusedViTAL)
    x = np.random.default_rng(0).integers(0, 256, (6, 3, 32, 32), dtype=np.uint8)
    logit, box = forward(det.model, x, det.device, batch=4)
    assert_same_outputs((logit, box), forward(plain, x, torch.device("cpu")))


def test_onnx_export_is_the_fused_graph_and_equals_torch(trained_checkpoint, tmp_path):
    path = tmp_path / "tiny.onnx"
    export_onnx(trained_checkpoint, path)
    graph = onnx.load(str(path)).graph
    ops = [n.op_type for n in graph.node]
    assert "BatchNormalization" not in ops
    assert ops.count("Conv") == 3 * 10  # per stem: 3 ResBlocks x (conv1, conv2, skip) + proj
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    plain = ViTALInference(model_from_checkpoint(trained_checkpoint)[0]).eval()
    for batch in (1, 5):
        x = torch.rand(batch, 3, 32, 32, generator=torch.Generator().manual_seed(batch))
        score, box = sess.run(None, {"images": x.numpy()})
        with torch.no_grad():
            ref = plain(x)
        assert_same_outputs((torch.from_numpy(score), torch.from_numpy(box)), ref)


def test_bench_counts_the_plain_parameters_and_the_same_flops():
    plain = ViTAL(preset_config("tiny", **SMALL)).eval()
    fused = fuse_for_inference(plain)
    assert count_gflops(fused, 32) == pytest.approx(count_gflops(plain, 32), rel=1e-9)
    res = bench_model("vital", plain, 32, runs=1, batch=2, batch_runs=1, onnx=False, warmup=0)
    assert res["parameters"] == count_parameters(plain)
    assert res["gflops"] == round(count_gflops(plain, 32), 4)


@pytest.mark.parametrize("grouped", [False, True])
def test_onnx_of_the_winograd_form_equals_torch(tmp_path, grouped):
    plain = random_batchnorm(ViTAL(preset_config("tiny", **SMALL)))
    fused = ViTALInference(fuse_for_inference(plain, winograd_min=1, grouped=grouped)).eval()
    path = tmp_path / "wino.onnx"
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter's notes on constant folding
        torch.onnx.export(fused, (torch.rand(2, 3, 32, 32),), str(path), input_names=["images"],
                          output_names=["score", "box"], dynamic_axes={"images": {0: "batch"}}, opset_version=17,
                          dynamo=False)
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    x = torch.rand(3, 3, 32, 32, generator=torch.Generator().manual_seed(7))
    score, box = sess.run(None, {"images": x.numpy()})
    with torch.no_grad():
        assert_same_outputs((torch.from_numpy(score), torch.from_numpy(box)), ViTALInference(plain).eval()(x))
