"""The inference form of a trained ViTAL: the same function in fewer, cheaper operations.

Built at load time from a ViTAL in eval mode (checkpoints keep the plain module's weights;
training uses the plain module). What changes is how the three stems are computed:

- every BatchNorm is folded into the convolution before it (eval mode: running statistics);
- the stems' weights are stacked per layer; ``grouped=True`` runs the three stems as one
  grouped convolution per layer (``groups=3``), but three separate chains measured faster
  (eager and ONNX Runtime, docs/experiments/fused-inference.md), so they are the default;
- a wide ResBlock's second convolution (paper: the 320 -> 320 one at S/4, about half of all
  the model's FLOPs) runs as Winograd F(2x2, 3x3): 16 batched matrix products over 4x4 tiles,
  2.25x fewer multiplications, weights transformed in float64 at load time;
- ReLU follows the max-pool (max-pool and ReLU commute, so this is exact) on 4x fewer values;
- the maps are kept channels_last (NHWC), oneDNN's native layout on a CPU; the stems' output
  is then already in token order (N, (S/8)^2, 3 e_d).

The class token, positional embedding, encoder and heads are the source model's own modules
(shared, not copied). Outputs equal the plain model's eval-mode outputs up to float rounding
(``tests/test_vital_fused.py``: max abs difference <= 1e-4 on logits and boxes). The ONNX
export (``artuga.model.export``) traces this form; channels_last is a memory layout only and
does not appear in the graph.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from artuga.model.vital import Stem, ViTAL
from torch import Tensor, nn

GROUPS = 3  # one group per stem (visual, thermal, lidar)
WINOGRAD_MIN = 128  # ResBlock conv2 input channels from which Winograd F(2x2, 3x3) pays off


def fold_batchnorm(conv: nn.Conv2d, bn: nn.BatchNorm2d | None = None) -> tuple[Tensor, Tensor]:
    """Weight (O, I, k, k) and bias (O,) of ``conv`` followed by ``bn`` in eval mode (bn None: conv alone).

    bn(conv(x)) = (W x + b - mean) * g / sqrt(var + eps) + beta = (s W) x + (b - mean) s + beta.
    """
    w = conv.weight.detach()
    b = conv.bias.detach() if conv.bias is not None else torch.zeros(w.shape[0], dtype=w.dtype, device=w.device)
    if bn is None:
        return w.clone(), b.clone()
    scale = bn.weight.detach() / torch.sqrt(bn.running_var + bn.eps)
    return w * scale[:, None, None, None], (b - bn.running_mean) * scale + bn.bias.detach()


#: G of Winograd F(2, 3) (Lavin & Gray 2016): U = G g G^T for a 3x3 kernel g.
WINOGRAD_G = ((1.0, 0.0, 0.0), (0.5, 0.5, 0.5), (0.5, -0.5, 0.5), (0.0, 0.0, 1.0))


def winograd_weights(w: Tensor) -> Tensor:
    """Grouped 3x3 weights (3 Co, Ci, 3, 3) -> Winograd F(2x2, 3x3) weights U (16, 3, Ci, Co),
    U[4 i + j, g] = (G w_g G^T)[i, j] transposed to (Ci, Co); computed in float64."""
    g = torch.tensor(WINOGRAD_G, dtype=torch.float64, device=w.device)
    u = torch.einsum("ir,ocrs,js->ijoc", g, w.double(), g)           # (4, 4, 3 Co, Ci)
    return u.reshape(16, GROUPS, w.shape[0] // GROUPS, w.shape[1]).transpose(2, 3).contiguous().to(w.dtype)


def winograd_conv3x3(x: Tensor, u: Tensor, bias: Tensor) -> Tensor:
    """Grouped 3x3 convolution (g groups), stride 1, padding 1, by Winograd F(2x2, 3x3).

    x (N, g Ci, H, W) with H, W even, u (16, g, Ci, Co) from :func:`winograd_weights`, bias
    (g Co,) -> (N, g Co, H, W), channels_last. Each 4x4 input tile d (stride 2) becomes
    V = B^T d B, the 16 tile positions are 16 batched matrix products V @ U over the channels
    (2.25x fewer multiplications than the direct convolution), and A^T M A gives the 2x2 outputs.
    """
    n, c, h, w = x.shape
    th, tw = h // 2, w // 2
    # rows 2t .. 2t+3 of the padded input are row pairs t and t+1: tiles without a gather
    r = F.pad(x, (1, 1, 1, 1)).permute(0, 2, 3, 1).reshape(n, th + 1, 2, w + 2, c)
    d0, d1, d2, d3 = r[:, :th, 0], r[:, :th, 1], r[:, 1:, 0], r[:, 1:, 1]
    t = torch.stack((d0 - d2, d1 + d2, d2 - d1, d1 - d3)).reshape(4, n, th, tw + 1, 2, c)  # B^T d
    e0, e1, e2, e3 = t[:, :, :, :tw, 0], t[:, :, :, :tw, 1], t[:, :, :, 1:, 0], t[:, :, :, 1:, 1]
    v = torch.stack((e0 - e2, e1 + e2, e2 - e1, e1 - e3), 1)         # (4, 4, N, th, tw, C): B^T d B
    groups, co = u.shape[1], u.shape[-1]
    v = v.reshape(16, n * th * tw, groups, c // groups).transpose(1, 2)   # (16, 3, P, Ci)
    m = torch.matmul(v, u).reshape(4, 4, groups, n, th, tw, co)
    a = torch.stack((m[0] + m[1] + m[2], m[1] - m[2] - m[3]))         # A^T M: (2, 4, 3, N, th, tw, Co)
    y = torch.stack((a[:, 0] + a[:, 1] + a[:, 2], a[:, 1] - a[:, 2] - a[:, 3]), 1)  # A^T M A
    y = y.permute(3, 4, 0, 5, 1, 2, 6).reshape(n, h, w, groups * co) + bias
    return y.permute(0, 3, 1, 2)


class FusedStems(nn.Module):
    """The three stems of a ViTAL, folded: (N, 3, S, S) -> (N, (S/8)^2, 3 e_d) tokens.

    Token channels are ordered as ``torch.cat`` of the stems' outputs (stem 0's e_d first),
    exactly what :meth:`ViTAL.embed` gives. The second convolution of a ResBlock at least
    ``winograd_min`` channels wide runs as Winograd F(2x2, 3x3) (:func:`winograd_conv3x3`).
    """

    def __init__(self, stems: Sequence[Stem], channels_last: bool = True, winograd_min: int = WINOGRAD_MIN,
                 grouped: bool = False) -> None:
        super().__init__()
        if len(stems) != GROUPS:
            raise ValueError(f"expected {GROUPS} stems, got {len(stems)}")
        self.channels_last = channels_last
        self.grouped = grouped
        self.winograd: list[bool] = []
        for i in range(len(stems[0].blocks)):
            blocks = [stem.blocks[i] for stem in stems]
            self._weights(f"conv1_{i}", [fold_batchnorm(b.conv1, b.bn1) for b in blocks])
            self._weights(f"skip{i}", [fold_batchnorm(b.skip) for b in blocks])
            second = [fold_batchnorm(b.conv2, b.bn2) for b in blocks]
            wide = blocks[0].conv2.in_channels >= winograd_min
            self.winograd.append(wide)
            if wide:
                self.register_buffer(f"conv2_{i}_u", winograd_weights(torch.cat([w for w, _ in second])),
                                     persistent=False)
                self.register_buffer(f"conv2_{i}_b", torch.cat([b for _, b in second]), persistent=False)
            else:
                self._weights(f"conv2_{i}", second)
        self._weights("proj", [fold_batchnorm(stem.proj) for stem in stems])

    def _weights(self, name: str, parts: list[tuple[Tensor, Tensor]]) -> None:
        w = torch.cat([w for w, _ in parts])
        if self.channels_last:
            w = w.contiguous(memory_format=torch.channels_last)
        self.register_buffer(f"{name}_w", w, persistent=False)
        self.register_buffer(f"{name}_b", torch.cat([b for _, b in parts]), persistent=False)

    def _conv(self, x: Tensor, name: str, g: slice) -> Tensor:
        w, b = getattr(self, f"{name}_w"), getattr(self, f"{name}_b")
        c = w.shape[0] // GROUPS
        groups = g.stop - g.start
        return F.conv2d(x, w[g.start * c:g.stop * c], b[g.start * c:g.stop * c], padding=1, groups=groups)

    def _chain(self, x: Tensor, g: slice) -> Tensor:
        """Stems ``g`` (a slice of the three): (N, |g|, S, S) -> (N, |g| e_d, S/8, S/8)."""
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        for i, wide in enumerate(self.winograd):
            a = F.relu(self._conv(x, f"conv1_{i}", g))
            if wide:
                u, b = getattr(self, f"conv2_{i}_u"), getattr(self, f"conv2_{i}_b")
                c = b.shape[0] // GROUPS
                y = winograd_conv3x3(a, u[:, g], b[g.start * c:g.stop * c])
            else:
                y = self._conv(a, f"conv2_{i}", g)
            x = F.relu(F.max_pool2d(y + self._conv(x, f"skip{i}", g), 2))    # (N, |g| c, H/2, W/2)
        return self._conv(x, "proj", g)

    def forward(self, x: Tensor) -> Tensor:
        if self.grouped:
            maps = self._chain(x, slice(0, GROUPS))
        else:
            maps = torch.cat([self._chain(x[:, i:i + 1], slice(i, i + 1)) for i in range(GROUPS)], dim=1)
        return maps.flatten(2).transpose(1, 2)


class FusedViTAL(ViTAL):
    """Inference-only ViTAL (eval mode): (N, 3, S, S) -> (objectness logit (N,), normalized xyxy box (N, 4)).

    The stems are :class:`FusedStems`; everything after them is the source model's modules.
    """

    def __init__(self, model: ViTAL, channels_last: bool = True, winograd_min: int = WINOGRAD_MIN,
                 grouped: bool = False) -> None:
        nn.Module.__init__(self)  # not ViTAL.__init__: the modules below are the trained model's
        self.config = model.config
        self.fused_stems = FusedStems(list(model.stems), channels_last, winograd_min, grouped)
        self.cls_token = model.cls_token
        self.pos_embed = model.pos_embed
        self.layers = model.layers
        self.norm = model.norm
        self.obj_head = model.obj_head
        self.box_head = model.box_head
        self.eval()

    def embed(self, x: Tensor) -> Tensor:
        """(N, 3, S, S) -> (N, (S/8)^2, 3 e_d) patch tokens."""
        return self.fused_stems(x)

    def train(self, mode: bool = True) -> FusedViTAL:
        if mode:
            raise RuntimeError("FusedViTAL is inference-only (BatchNorm is folded); train the plain ViTAL")
        return super().train(False)


@torch.no_grad()
def fuse_for_inference(model: nn.Module, channels_last: bool = True, winograd_min: int = WINOGRAD_MIN,
                       grouped: bool = False) -> nn.Module:
    """The inference form of ``model``, in eval mode: a :class:`FusedViTAL` for a ViTAL with three
    stems; any other network (the ``arch='vit'`` control, an already fused model) as it is."""
    model.eval()
    if type(model) is ViTAL and len(model.stems) == GROUPS:
        return FusedViTAL(model, channels_last, winograd_min, grouped).to(next(model.parameters()).device)
    return model
