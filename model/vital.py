"""ViTAL: the paper's multimodal vision transformer for landing-marker detection (docs/model.md#reading-of-the-paper).

    input (N, 3, S, S) float in [0, 1], channels (visual, thermal, lidar) as dataset.yaml
      -> three independent stems, one per channel: 3 x [ResBlock(c_in -> w_i) + ReLU + maxpool 2]
         then conv3x3 p1 -> e_d channels; S -> S/8 (160 -> 20x20 maps)
      -> concat along channels (3 e_d), flatten: (S/8)^2 tokens of 3 e_d; class token;
         learned positional embedding ((S/8)^2 + 1, 3 e_d)
      -> ``depth`` pre-LN encoder layers (fused ``scaled_dot_product_attention``, FFN width
         ``ffn_dim``, GELU), final LayerNorm
      -> class token -> two MLP heads: Linear(3 e_d, h) + LayerNorm + GELU + Dropout(0.2) + Linear(h, k),
         k = 1 (objectness logit) and k = 4 (box)

Box parameterization: the box head's 4 outputs go through a sigmoid and are read as
(cx, cy, w, h) in [0, 1] of the input size; :func:`ViTAL.forward` returns them as
normalized xyxy (xmin = cx - w/2, ...), which may leave [0, 1] slightly; predictions are
clipped to the image by ``artuga.model.inference.Detections``. Objectness is a logit (sigmoid -> score).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import torch
import torch.nn.functional as F
from artuga.model.box_ops import box_cxcywh_to_xyxy
from torch import Tensor, nn

PRESETS: dict[str, dict[str, Any]] = {
    # widths chosen by measuring CPU latency against ViT-B/16 (docs/model.md): narrow early
    # blocks at full resolution, a wide last block at 1/4 resolution.
    "paper": {"input_size": 160, "widths": (16, 32, 320), "embed_dim": 128, "depth": 6, "heads": 6,
              "ffn_dim": 512, "head_hidden": 128},
    # CPU-friendly: trains the 914-frame recipe in minutes on 2 cores.
    "tiny": {"input_size": 96, "widths": (8, 16, 32), "embed_dim": 32, "depth": 2, "heads": 3,
             "ffn_dim": 192, "head_hidden": 64},
    # Table IV's control: tiny's encoder and heads behind a patch embedding (model/vit_plain.py);
    # one more encoder layer brings it to about tiny's parameter count.
    "tiny-vit": {"input_size": 96, "widths": (8, 16, 32), "embed_dim": 32, "depth": 3, "heads": 3,
                 "ffn_dim": 192, "head_hidden": 64, "arch": "vit"},
}


ARCHS = ("vital", "vit")


@dataclass
class ViTALConfig:
    """Architecture hyper-parameters (stored in every checkpoint)."""

    preset: str = "paper"
    input_size: int = 160
    widths: tuple[int, int, int] = (16, 32, 320)
    embed_dim: int = 128          # e_d: channels of each stem's output; d_model = 3 * e_d
    depth: int = 6
    heads: int = 6
    ffn_dim: int = 512
    head_hidden: int = 128
    dropout: float = 0.1          # residual / FFN dropout in the encoder
    attn_dropout: float = 0.0     # dropout on the attention map (0 keeps the fused CPU kernel)
    head_dropout: float = 0.2
    in_channels: int = 3
    extra: dict[str, Any] = field(default_factory=dict)
    arch: str = "vital"           # "vital" (three conv stems) or "vit" (plain patch embedding, model/vit_plain.py)

    @property
    def d_model(self) -> int:
        return self.in_channels * self.embed_dim

    @property
    def grid(self) -> int:
        return self.input_size // 8

    def validate(self) -> None:
        if self.input_size <= 0 or self.input_size % 8:
            raise ValueError(f"input size must be a positive multiple of 8, got {self.input_size}")
        if len(self.widths) != 3 or min(self.widths) <= 0:
            raise ValueError(f"widths must be 3 positive integers, got {self.widths}")
        if self.d_model % self.heads:
            raise ValueError(f"heads ({self.heads}) must divide d_model 3*e_d = {self.d_model}")
        if self.depth < 1:
            raise ValueError(f"depth must be >= 1, got {self.depth}")
        if self.arch not in ARCHS:
            raise ValueError(f"arch must be one of {', '.join(ARCHS)}, got {self.arch!r}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["widths"] = list(self.widths)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ViTALConfig:
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown config keys {sorted(unknown)}")
        d = dict(d)
        if "widths" in d:
            d["widths"] = tuple(int(w) for w in d["widths"])
        cfg = cls(**d)
        cfg.validate()
        return cfg


def preset_config(name: str = "paper", **overrides: Any) -> ViTALConfig:
    """The named preset with ``overrides`` (None values ignored) applied, validated."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r} (choose from {', '.join(PRESETS)})")
    cfg = ViTALConfig(preset=name, **PRESETS[name])
    changes = {k: v for k, v in overrides.items() if v is not None}
    if "widths" in changes:
        changes["widths"] = tuple(int(w) for w in changes["widths"])
    cfg = replace(cfg, **changes)
    cfg.validate()
    return cfg


class ResBlock(nn.Module):
    """[conv3x3 s1 p1, BN, ReLU, conv3x3 s1 p1, BN] + conv3x3 p1 residual -> add -> ReLU -> maxpool 2.

    (N, c_in, H, W) -> (N, c_out, H/2, W/2).
    """

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, 1, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.skip = nn.Conv2d(c_in, c_out, 3, 1, 1)

    def forward(self, x: Tensor) -> Tensor:
        y = self.bn2(self.conv2(F.relu(self.bn1(self.conv1(x)))))
        return F.max_pool2d(F.relu(y + self.skip(x)), 2)


class Stem(nn.Module):
    """One modality: (N, 1, S, S) -> (N, e_d, S/8, S/8)."""

    def __init__(self, widths: tuple[int, int, int], embed_dim: int) -> None:
        super().__init__()
        chans = (1, *widths)
        self.blocks = nn.Sequential(*(ResBlock(chans[i], chans[i + 1]) for i in range(3)))
        self.proj = nn.Conv2d(widths[-1], embed_dim, 3, 1, 1)

    def forward(self, x: Tensor) -> Tensor:
        return self.proj(self.blocks(x))


class EncoderLayer(nn.Module):
    """Pre-LN transformer layer with fused attention: (N, T, D) -> (N, T, D)."""

    def __init__(self, d: int, heads: int, ffn: int, dropout: float, attn_dropout: float) -> None:
        super().__init__()
        self.heads = heads
        self.attn_dropout = attn_dropout
        self.norm1 = nn.LayerNorm(d)
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)
        self.norm2 = nn.LayerNorm(d)
        self.fc1 = nn.Linear(d, ffn)
        self.fc2 = nn.Linear(ffn, d)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        n, t, d = x.shape
        qkv = self.qkv(self.norm1(x)).reshape(n, t, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv.unbind(0)
        a = F.scaled_dot_product_attention(q, k, v, dropout_p=self.attn_dropout if self.training else 0.0)
        x = x + self.drop(self.proj(a.transpose(1, 2).reshape(n, t, d)))
        return x + self.drop(self.fc2(self.drop(F.gelu(self.fc1(self.norm2(x))))))


def mlp_head(d: int, hidden: int, k: int, dropout: float) -> nn.Sequential:
    """Linear(d, hidden) + LayerNorm + GELU + Dropout + Linear(hidden, k)."""
    return nn.Sequential(nn.Linear(d, hidden), nn.LayerNorm(hidden), nn.GELU(), nn.Dropout(dropout),
                         nn.Linear(hidden, k))


class ViTAL(nn.Module):
    """(N, 3, S, S) in [0, 1] -> (objectness logit (N,), normalized xyxy box (N, 4))."""

    def __init__(self, config: ViTALConfig) -> None:
        super().__init__()
        config.validate()
        self.config = config
        d = config.d_model
        self.stems = nn.ModuleList(Stem(config.widths, config.embed_dim) for _ in range(config.in_channels))
        self.cls_token = nn.Parameter(torch.zeros(1, 1, d))
        self.pos_embed = nn.Parameter(torch.zeros(1, config.grid**2 + 1, d))
        self.layers = nn.ModuleList(EncoderLayer(d, config.heads, config.ffn_dim, config.dropout,
                                                 config.attn_dropout) for _ in range(config.depth))
        self.norm = nn.LayerNorm(d)
        self.obj_head = mlp_head(d, config.head_hidden, 1, config.head_dropout)
        self.box_head = mlp_head(d, config.head_hidden, 4, config.head_dropout)
        nn.init.trunc_normal_(self.pos_embed, std=0.02)
        nn.init.trunc_normal_(self.cls_token, std=0.02)

    def embed(self, x: Tensor) -> Tensor:
        """(N, 3, S, S) -> (N, (S/8)^2, 3 e_d) patch tokens: the three stems, concatenated."""
        maps = torch.cat([stem(x[:, i:i + 1]) for i, stem in enumerate(self.stems)], dim=1)
        return maps.flatten(2).transpose(1, 2)

    def tokens(self, x: Tensor) -> Tensor:
        """(N, 3, S, S) -> (N, (S/8)^2 + 1, 3 e_d) encoder input."""
        tok = self.embed(x)
        cls = self.cls_token.expand(tok.shape[0], -1, -1)
        return torch.cat((cls, tok), dim=1) + self.pos_embed

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        h = self.tokens(x)
        for layer in self.layers:
            h = layer(h)
        c = self.norm(h[:, 0])
        obj = self.obj_head(c).squeeze(-1)
        box = box_cxcywh_to_xyxy(torch.sigmoid(self.box_head(c)))
        return obj, box


class ViTALInference(nn.Module):
    """Deployment wrapper (ONNX): (N, 3, S, S) -> (score (N,) in [0, 1], box (N, 4) xyxy in [0, 1])."""

    def __init__(self, model: ViTAL) -> None:
        super().__init__()
        self.model = model

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        obj, box = self.model(x)
        return torch.sigmoid(obj), box.clamp(0.0, 1.0)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def build_model(config: ViTALConfig) -> ViTAL:
    return ViTAL(config)
