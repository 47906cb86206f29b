"""ViT-B/16 baseline from torch.nn (Dosovitskiy et al. 2021) on 3x160x160.

Patch 16 (10x10 = 100 patches + class token), d_model 768, 12 layers, 12 heads, MLP 3072,
pre-LN (``nn.TransformerEncoderLayer``, whose attention is ``scaled_dot_product_attention``),
with the same two outputs as ViTAL (objectness logit, normalized xyxy box): about 86 M parameters.
"""

from __future__ import annotations

import torch
from artuga.model.box_ops import box_cxcywh_to_xyxy
from torch import Tensor, nn


class ViTB16(nn.Module):
    """(N, 3, S, S) -> (objectness logit (N,), normalized xyxy box (N, 4))."""

    def __init__(self, input_size: int = 160, patch: int = 16, d: int = 768, depth: int = 12, heads: int = 12,
                 mlp: int = 3072, dropout: float = 0.0) -> None:
        super().__init__()
        if input_size % patch:
            raise ValueError(f"input size {input_size} is not a multiple of the patch size {patch}")
        self.patch_embed = nn.Conv2d(3, d, patch, patch)
        n = (input_size // patch) ** 2
        self.cls_token = nn.Parameter(torch.zeros(1, 1, d))
        self.pos_embed = nn.Parameter(torch.zeros(1, n + 1, d))
        layer = nn.TransformerEncoderLayer(d, heads, mlp, dropout, activation="gelu", batch_first=True,
                                           norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, depth, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, 5)
        nn.init.trunc_normal_(self.pos_embed, std=0.02)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        tok = self.patch_embed(x).flatten(2).transpose(1, 2)
        tok = torch.cat((self.cls_token.expand(tok.shape[0], -1, -1), tok), dim=1) + self.pos_embed
        c = self.norm(self.encoder(tok)[:, 0])
        out = self.head(c)
        return out[:, 0], box_cxcywh_to_xyxy(torch.sigmoid(out[:, 1:]))
