"""A plain ViT of ViTAL's size: the same encoder and heads, a patch embedding instead of the conv stems.

The control of the paper's Table IV on equal terms: ViTAL's three convolutional stems
(docs/model.md#architecture) are replaced by one linear patch embedding (a stride-P P x P
convolution over the stacked 3-channel image, P = 8, so the token grid is ViTAL's S/8 x S/8);
everything else is ViTAL's own code: class token, learned positional embedding, pre-LN
encoder layers, final LayerNorm, the two MLP heads and the box parameterization. The
preset ``tiny-vit`` (model/vital.py) adds one encoder layer, which brings it to tiny's
parameter count; it trains with the same recipe (``artuga train --preset tiny-vit``).

    input (N, 3, S, S) -> Conv2d(3, 3 e_d, P, stride P) -> (S/P)^2 tokens + class token + position
      -> ``depth`` encoder layers -> LayerNorm -> class token -> objectness logit (N,), xyxy box (N, 4)
"""

from __future__ import annotations

from artuga.model.vital import ViTAL, ViTALConfig
from torch import Tensor, nn

PATCH = 8  # ViTAL's stems downsample by 8: the same token grid


class PlainViT(ViTAL):
    """ViTAL with the stems replaced by a patch embedding: (N, 3, S, S) -> (logit (N,), xyxy box (N, 4))."""

    def __init__(self, config: ViTALConfig) -> None:
        super().__init__(config)
        del self.stems
        self.patch_embed = nn.Conv2d(config.in_channels, config.d_model, PATCH, PATCH)

    def embed(self, x: Tensor) -> Tensor:
        """(N, 3, S, S) -> (N, (S/8)^2, 3 e_d) linear patch tokens."""
        return self.patch_embed(x).flatten(2).transpose(1, 2)


def build_model(config: ViTALConfig) -> nn.Module:
    """The network a config describes: :class:`ViTAL` or, for ``arch='vit'``, :class:`PlainViT`."""
    return PlainViT(config) if config.arch == "vit" else ViTAL(config)
