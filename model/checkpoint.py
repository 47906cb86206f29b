"""ViTAL checkpoints: save atomically, load with ``torch.load(weights_only=True)``.

A checkpoint is a dict of tensors, numbers, strings, lists and dicts only::

    format      "artuga.vital"        version  1
    config      ViTALConfig.to_dict() (preset, input_size, widths, embed_dim, depth, heads, ...)
    channels    dataset.yaml channel order the model was trained on, e.g. [visual, thermal, lidar]
    model       model state dict                   epoch   completed epochs (1-based)
    optimizer   AdamW state dict                   scheduler  ReduceLROnPlateau or LambdaLR (cosine) state dict
    scaler      GradScaler state dict (CUDA AMP; {} otherwise)
    rng         {"torch": ByteTensor, "cuda": [ByteTensor, ...]}
    best_val_loss, bad_epochs, best_epoch, history (list of results.csv rows), train (options)
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import torch
from artuga.core.errors import DataError
from artuga.core.io import atomic_path
from artuga.model.vit_plain import build_model
from artuga.model.vital import ViTAL, ViTALConfig

FORMAT = "artuga.vital"
VERSION = 1


def save_checkpoint(path: str | Path, ckpt: dict[str, Any]) -> None:
    """torch.save ``ckpt`` to ``path`` atomically (temporary name, then rename)."""
    ckpt = {"format": FORMAT, "version": VERSION, **ckpt}
    with atomic_path(path) as tmp:
        torch.save(ckpt, tmp)


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu",
                    expect_preset: str | None = None) -> dict[str, Any]:
    """Load and check a ViTAL checkpoint; one-line DataError naming the file on any problem."""
    path = Path(path)
    if not path.is_file():
        raise DataError("checkpoint not found", path)
    import zipfile

    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive; anything else is not a checkpoint
        raise DataError("not a PyTorch checkpoint (torch.save writes a zip archive; this file is not one)", path)
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DataError(f"not a loadable checkpoint (weights_only load refused: {first[:160]})",
                        path) from exc
    except Exception as exc:  # noqa: BLE001 - torch.load on arbitrary bytes raises many kinds
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DataError(f"not a PyTorch checkpoint ({first[:160]})", path) from exc
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise DataError("not an artuga ViTAL checkpoint (no format: artuga.vital entry; was it written by "
                        "`artuga train`?)", path)
    if int(ckpt.get("version", 0)) > VERSION:
        raise DataError(f"checkpoint version {ckpt.get('version')} is newer than this artuga ({VERSION})",
                        path)
    for key in ("config", "model"):
        if key not in ckpt:
            raise DataError(f"checkpoint has no {key!r} entry", path)
    try:
        config_of(ckpt)
    except (ValueError, TypeError) as exc:
        raise DataError(f"bad model config in checkpoint ({exc})", path) from exc
    preset = ckpt["config"].get("preset")
    if expect_preset is not None and preset != expect_preset:
        raise DataError(f"checkpoint is for preset {preset!r}, not {expect_preset!r}", path)
    return ckpt


def config_of(ckpt: dict[str, Any]) -> ViTALConfig:
    return ViTALConfig.from_dict(ckpt["config"])


#: What runs written before `--focal-alpha` and `--lr-schedule` existed trained with (their
#: checkpoints have no such key): the paper's alpha and scheduler, whatever today's defaults are.
PRE_OPTION_TRAIN_ARGS: dict[str, Any] = {"focal_alpha": 0.25, "lr_schedule": "plateau"}


def train_args_of(ckpt: dict[str, Any]) -> dict[str, Any]:
    """The training options stored in a checkpoint ("train"), PRE_OPTION_TRAIN_ARGS where missing."""
    return {**PRE_OPTION_TRAIN_ARGS, **dict(ckpt.get("train", {}))}


def model_from_checkpoint(path: str | Path, map_location: str | torch.device = "cpu",
                          expect_preset: str | None = None) -> tuple[ViTAL, dict[str, Any]]:
    """(model in eval mode with the checkpoint's weights, checkpoint dict)."""
    ckpt = load_checkpoint(path, map_location, expect_preset)
    model = build_model(config_of(ckpt))
    try:
        model.load_state_dict(ckpt["model"])
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()
        detail = " ".join(s.strip() for s in first[:2])[:200]
        raise DataError(f"weights do not fit the stored {ckpt['config'].get('preset')!r} config ({detail})",
                        path) from exc
    model.eval()
    return model, ckpt
