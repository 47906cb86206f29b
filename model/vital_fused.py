"""The inference form of a trained ViTAL: the same function in fewer, cheaper operations.

Built at load time from a ViTAL in eval mode (checkpoints keep the plain module's weights;
training uses the plain module). What changes is how the three stems are computed:

- every BatchNorm is folded into the convolution before it (eval mode: running statistics);
- the three stems run as one grouped convolution per layer (``groups=3``, the stems' weights
  stacked), reading the (N, 3, S, S) image directly instead of three one-channel slices;
- in each ResBlock, conv1 and the residual conv (same input, both 3x3 p1) are one convolution
  with twice the outputs, split afterwards;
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


class FusedStems(nn.Module):
    """The three stems of a ViTAL as grouped convolutions: (N, 3, S, S) -> (N, (S/8)^2, 3 e_d) tokens.

    Token channels are ordered as ``torch.cat`` of the stems' outputs (stem 0's e_d first),
    exactly what :meth:`ViTAL.embed` gives.
    """

    def __init__(self, stems: Sequence[Stem], channels_last: bool = True) -> None:
        super().__init__()
        if len(stems) != GROUPS:
            raise ValueError(f"expected {GROUPS} stems, got {len(stems)}")
        self.channels_last = channels_last
        self.widths: list[int] = []
        for i in range(len(stems[0].blocks)):
            first_w, first_b, second_w, second_b = [], [], [], []
            for stem in stems:
                blk = stem.blocks[i]
                w1, b1 = fold_batchnorm(blk.conv1, blk.bn1)
                ws, bs = fold_batchnorm(blk.skip)
                w2, b2 = fold_batchnorm(blk.conv2, blk.bn2)
                first_w += [w1, ws]
                first_b += [b1, bs]
                second_w.append(w2)
                second_b.append(b2)
            self.widths.append(int(second_w[0].shape[0]))
            self._weights(f"first{i}", first_w, first_b)
            self._weights(f"second{i}", second_w, second_b)
        proj = [fold_batchnorm(stem.proj) for stem in stems]
        self._weights("proj", [w for w, _ in proj], [b for _, b in proj])

    def _weights(self, name: str, ws: list[Tensor], bs: list[Tensor]) -> None:
        w = torch.cat(ws)
        if self.channels_last:
            w = w.contiguous(memory_format=torch.channels_last)
        self.register_buffer(f"{name}_w", w, persistent=False)
        self.register_buffer(f"{name}_b", torch.cat(bs), persistent=False)

    def _conv(self, x: Tensor, name: str) -> Tensor:
        return F.conv2d(x, getattr(self, f"{name}_w"), getattr(self, f"{name}_b"), padding=1, groups=GROUPS)

    def forward(self, x: Tensor) -> Tensor:
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        for i, c in enumerate(self.widths):
            both = self._conv(x, f"first{i}")
            h, w = both.shape[-2:]
            both = both.reshape(-1, GROUPS, 2, c, h, w)                    # (N, 3, [conv1, skip], c, H, W)
            a = F.relu(both[:, :, 0]).reshape(-1, GROUPS * c, h, w)        # (N, 3c, H, W)
            if self.channels_last:
                a = a.contiguous(memory_format=torch.channels_last)
            y = self._conv(a, f"second{i}") + both[:, :, 1].reshape(-1, GROUPS * c, h, w)
            x = F.relu(F.max_pool2d(y, 2))                                 # (N, 3c, H/2, W/2)
        return self._conv(x, "proj").flatten(2).transpose(1, 2)


class FusedViTAL(ViTAL):
    """Inference-only ViTAL (eval mode): (N, 3, S, S) -> (objectness logit (N,), normalized xyxy box (N, 4)).

    The stems are :class:`FusedStems`; everything after them is the source model's modules.
    """

    def __init__(self, model: ViTAL, channels_last: bool = True) -> None:
        nn.Module.__init__(self)  # not ViTAL.__init__: the modules below are the trained model's
        self.config = model.config
        self.fused_stems = FusedStems(list(model.stems), channels_last)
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
def fuse_for_inference(model: nn.Module, channels_last: bool = True) -> nn.Module:
    """The inference form of ``model``, in eval mode: a :class:`FusedViTAL` for a ViTAL with three
    stems; any other network (the ``arch='vit'`` control, an already fused model) as it is."""
    model.eval()
    if type(model) is ViTAL and len(model.stems) == GROUPS:
        return FusedViTAL(model, channels_last).to(next(model.parameters()).device)
    return model
