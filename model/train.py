"""Training ViTAL with the paper's recipe (docs/model.md): AdamW, ReduceLROnPlateau, early stopping.

``train(TrainOptions)`` writes into RUNDIR:

    results.csv  one row per epoch (epoch, lr, train/val loss parts, acc_obj, acc_box, acc, tpr,
                 ap50, ap50_95 on the validation split, seconds)
    results.png  curves of losses, accuracies, AP and learning rate
    last.pt      checkpoint after every epoch (model, optimizer, scheduler, scaler, RNG, epoch, history)
    best.pt      checkpoint of the epoch with the lowest validation loss

``--resume`` reloads last.pt and continues exactly: the shuffling of epoch e depends only on
(seed, e), dropout draws on the saved torch RNG state, so on CPU 2 epochs straight and
1 epoch + resume 1 epoch give the same weights. Several processes (``torchrun``) train with
DistributedDataParallel and a DistributedSampler; rank 0 validates and writes.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
import torch.distributed as dist
from artuga.core.console import info, warn
from artuga.core.errors import DataError, OutputError, UsageError
from artuga.core.io import write_text_atomic
from artuga.model.checkpoint import config_of, load_checkpoint, save_checkpoint
from artuga.model.data import FusedDataset, check_training_data
from artuga.model.losses import BOX_LOSSES, detection_loss
from artuga.model.vital import ViTAL, ViTALConfig, count_parameters, decode, preset_config
from torch.utils.data import DataLoader, RandomSampler
from torch.utils.data.distributed import DistributedSampler

RESULTS_COLUMNS = ["epoch", "lr", "train_loss", "train_obj_loss", "train_box_loss", "val_loss",
                   "val_obj_loss", "val_box_loss", "acc_obj", "acc_box", "acc", "tpr", "tnr", "ap50",
                   "ap50_95", "seconds"]

# Default epochs per preset: the paper's 200; tiny is sized to train the 914-frame recipe
# (about 6900 augmented images at 96x96) in under 20 minutes on a 2-core CPU.
DEFAULT_EPOCHS = {"paper": 200, "tiny": 8}

ProgressFn = Callable[[Iterable[Any], int, str], Iterator[Any]]


@dataclass
class TrainOptions:
    data: Path
    out: Path | None = None
    preset: str = "auto"             # auto: paper on a GPU, tiny on CPU
    epochs: int | None = None        # None: 200 (paper), or the resumed run's value
    batch: int = 16
    lr: float = 3e-4
    patience: int = 30
    lr_patience: int = 10
    resume: bool = False
    seed: int = 0
    device: str = "auto"
    workers: int = 0
    loss: str = "ciou"
    w_obj: float = 1.0
    w_box: float = 1.0
    amp: bool = True
    overrides: dict[str, Any] = field(default_factory=dict)  # input_size, widths, depth, heads, embed_dim
    runs_root: Path = Path("runs/train")
    figures: bool = True
    threads: int | None = None       # torch intra-op threads (None: torch's default)


def pick_device(name: str) -> torch.device:
    """'auto' -> cuda, then mps, then cpu; an unavailable explicit choice is a UsageError."""
    if name == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda")
        if getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available():
            return torch.device("mps")
        return torch.device("cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise UsageError("--device cuda: no CUDA device is available")
    if name == "mps" and not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
        raise UsageError("--device mps: no MPS device is available")
    if name not in ("cpu", "cuda", "mps") and not name.startswith("cuda:"):
        raise UsageError(f"--device must be auto, cpu, cuda or mps, got {name!r}")
    return torch.device(name)


def next_run_dir(root: Path, stem: str = "exp") -> Path:
    """runs/train/exp, exp2, exp3, ... : the first name that does not exist yet."""
    i = 1
    while True:
        cand = root / (stem if i == 1 else f"{stem}{i}")
        if not cand.exists():
            return cand
        i += 1


def latest_run_dir(root: Path) -> Path | None:
    """The most recently modified run under ``root`` that has a last.pt."""
    if not root.is_dir():
        return None
    runs = [p for p in root.iterdir() if (p / "last.pt").is_file()]
    return max(runs, key=lambda p: (p / "last.pt").stat().st_mtime) if runs else None


class _Dist:
    """torchrun environment (WORLD_SIZE > 1) or a single process."""

    def __init__(self, device: torch.device) -> None:
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        self.enabled = self.world > 1
        self.device = device
        if self.enabled:
            if device.type == "cuda":
                self.device = torch.device("cuda", self.local_rank)
                torch.cuda.set_device(self.device)
            if not dist.is_initialized():
                dist.init_process_group("nccl" if device.type == "cuda" else "gloo")

    @property
    def main(self) -> bool:
        return self.rank == 0

    def broadcast(self, values: list[float]) -> list[float]:
        if not self.enabled:
            return values
        t = torch.tensor(values, dtype=torch.float64)
        if self.device.type == "cuda":
            t = t.to(self.device)
        dist.broadcast(t, 0)
        return [float(v) for v in t.cpu().tolist()]

    def barrier(self) -> None:
        if self.enabled:
            dist.barrier()

    def close(self) -> None:
        if self.enabled and dist.is_initialized():
            dist.destroy_process_group()


def _resolve_config(opts: TrainOptions, device: torch.device) -> ViTALConfig:
    preset = opts.preset
    if preset == "auto":
        preset = "tiny" if device.type == "cpu" else "paper"
    try:
        return preset_config(preset, **opts.overrides)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc


def _rng_state(device: torch.device) -> dict[str, Any]:
    state: dict[str, Any] = {"torch": torch.get_rng_state()}
    if device.type == "cuda":
        state["cuda"] = [s for s in torch.cuda.get_rng_state_all()]
    return state


def _set_rng_state(state: dict[str, Any], device: torch.device) -> None:
    torch.set_rng_state(state["torch"])
    if device.type == "cuda" and state.get("cuda"):
        torch.cuda.set_rng_state_all(state["cuda"])


@torch.no_grad()
def predict_arrays(model: torch.nn.Module, dataset: FusedDataset, device: torch.device, batch: int = 64,
                   amp: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """Raw outputs over a dataset: (objectness logits (N,), normalized xyxy boxes (N, 4)), on CPU, float32."""
    model.eval()
    objs, boxes = [], []
    loader = DataLoader(dataset, batch_size=batch, shuffle=False, num_workers=0)
    for x, _, _, _ in loader:
        with _autocast(device, amp):
            o, b = model(x.to(device, non_blocking=True))
        objs.append(o.float().cpu())
        boxes.append(b.float().cpu())
    if not objs:
        return torch.zeros(0), torch.zeros(0, 4)
    return torch.cat(objs), torch.cat(boxes)


def predictions_frame(images: Iterable[str], obj: torch.Tensor, box: torch.Tensor, width: float,
                      height: float) -> pd.DataFrame:
    """docs/formats.md#predictions predictions (image, score, xmin, ymin, xmax, ymax), one row per image, pixels."""
    score, xyxy = decode(obj, box, width, height)
    xyxy_np = xyxy.double().numpy()
    return pd.DataFrame({"image": list(images), "score": score.double().numpy(),
                         "xmin": xyxy_np[:, 0], "ymin": xyxy_np[:, 1], "xmax": xyxy_np[:, 2],
                         "ymax": xyxy_np[:, 3]})


def _autocast(device: torch.device, amp: bool) -> contextlib.AbstractContextManager[Any]:
    if amp and device.type == "cuda":
        return torch.autocast("cuda", dtype=torch.float16)
    return contextlib.nullcontext()


def validation_metrics(labels: pd.DataFrame, preds: pd.DataFrame) -> dict[str, float]:
    """acc_obj, acc_box, acc, tpr, tnr, ap50, ap50_95 via artuga.metrics.evaluate (NaN if unavailable)."""
    keys = ("acc_obj", "acc_box", "acc", "tpr", "tnr", "ap50", "ap50_95")
    try:
        from artuga.metrics import evaluate
    except ImportError:
        return {k: math.nan for k in keys}
    m = evaluate(labels, preds, conf=0.5)
    return {k: float(m.get(k, math.nan)) for k in keys}


def write_results(path: Path, history: list[dict[str, Any]]) -> None:
    df = pd.DataFrame(history, columns=RESULTS_COLUMNS)
    write_text_atomic(path, df.to_csv(index=False, float_format="%.6g"))


def plot_results(path: Path, history: list[dict[str, Any]]) -> None:
    """results.png: loss parts, accuracies and AP, learning rate against epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from artuga.core.io import atomic_path

    df = pd.DataFrame(history, columns=RESULTS_COLUMNS)
    fig, axes = plt.subplots(1, 4, figsize=(18, 4))
    for part, ax in zip(("loss", "obj_loss", "box_loss"), axes[:3], strict=True):
        ax.plot(df["epoch"], df[f"train_{part}"], label="train")
        ax.plot(df["epoch"], df[f"val_{part}"], label="val")
        ax.set_title(part.replace("_", " "))
        ax.set_xlabel("epoch")
        ax.legend()
    ax = axes[3]
    for col in ("acc_obj", "acc_box", "acc", "ap50", "ap50_95"):
        ax.plot(df["epoch"], df[col], label=col)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("epoch")
    ax.set_title("validation")
    ax.legend(fontsize=8)
    ax2 = ax.twinx()
    ax2.semilogy(df["epoch"], df["lr"], "k:", label="lr")
    ax2.set_ylabel("lr (dotted)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)


def _plain_progress(items: Iterable[Any], total: int, description: str) -> Iterator[Any]:
    yield from items


def train(opts: TrainOptions, progress: ProgressFn | None = None) -> dict[str, Any]:
    """Train (or resume) ViTAL; returns a summary dict (run dir, epochs, best epoch, last row)."""
    progress = progress or _plain_progress
    if opts.loss not in BOX_LOSSES:
        raise UsageError(f"--loss must be one of {', '.join(BOX_LOSSES)}, got {opts.loss!r}")
    if opts.batch < 1 or opts.lr <= 0 or opts.patience < 1:
        raise UsageError("--batch and --patience must be >= 1 and --lr > 0")
    if opts.threads:
        torch.set_num_threads(opts.threads)
    device = pick_device(opts.device)
    ddp = _Dist(device)
    device = ddp.device
    try:
        return _train(opts, device, ddp, progress)
    finally:
        ddp.close()


def _run_dir(opts: TrainOptions) -> Path:
    if opts.resume:
        if opts.out is not None:
            run = opts.out
        else:
            found = latest_run_dir(opts.runs_root)
            if found is None:
                raise DataError("nothing to resume: no run with a last.pt here (give --out RUNDIR)",
                                opts.runs_root)
            run = found
        if not (run / "last.pt").is_file():
            raise DataError("nothing to resume: last.pt not found", run / "last.pt")
        return run
    if opts.out is not None:
        run = opts.out
        if run.exists() and not run.is_dir():
            raise OutputError("exists and is not a folder", run)
        if run.is_dir() and any(run.iterdir()):
            raise OutputError("run folder is not empty (use --resume to continue it, or another --out)", run)
        return run
    return next_run_dir(opts.runs_root)


def _train(opts: TrainOptions, device: torch.device, ddp: _Dist, progress: ProgressFn) -> dict[str, Any]:
    info_, labels = check_training_data(opts.data)
    run = _run_dir(opts)
    ckpt: dict[str, Any] | None = None
    if opts.resume:
        explicit = None if opts.preset == "auto" else opts.preset
        ckpt = load_checkpoint(run / "last.pt", "cpu", expect_preset=explicit)
        cfg = config_of(ckpt)
        if opts.overrides:
            wanted = preset_config(cfg.preset, **opts.overrides)
            if wanted.to_dict() != cfg.to_dict():
                raise UsageError(f"{run / 'last.pt'}: the model overrides differ from the run being resumed")
        channels = list(ckpt.get("channels", info_.channels))
    else:
        cfg = _resolve_config(opts, device)
        channels = list(info_.channels)
    train_labels = labels[labels["split"] == "train"]
    val_labels = labels[labels["split"] == "val"].reset_index(drop=True)
    train_ds = FusedDataset(opts.data, "train", cfg.input_size, channels, labels=train_labels, info=info_)
    val_ds = FusedDataset(opts.data, "val", cfg.input_size, channels, labels=val_labels, info=info_)
    if ddp.main:
        try:
            run.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot create the run folder ({exc.strerror or exc})", run) from exc
    ddp.barrier()

    torch.manual_seed(opts.seed)
    model = ViTAL(cfg).to(device)
    optimizer = torch.optim.AdamW(model.parameters(), lr=opts.lr, betas=(0.9, 0.999), eps=1e-8,
                                  weight_decay=0.01)
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(optimizer, mode="min", factor=0.1,
                                                           patience=opts.lr_patience, threshold=0.05,
                                                           min_lr=1e-6)
    use_amp = opts.amp and device.type == "cuda"
    scaler = torch.amp.GradScaler("cuda", enabled=use_amp)
    history: list[dict[str, Any]] = []
    start_epoch = 0
    best_val, bad_epochs, best_epoch = math.inf, 0, 0
    train_args = {"seed": opts.seed, "batch": opts.batch, "lr": opts.lr, "patience": opts.patience,
                  "lr_patience": opts.lr_patience, "loss": opts.loss, "w_obj": opts.w_obj,
                  "w_box": opts.w_box,
                  "epochs": opts.epochs if opts.epochs is not None else DEFAULT_EPOCHS.get(cfg.preset, 200),
                  "data": str(opts.data)}
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        scheduler.load_state_dict(ckpt["scheduler"])
        if use_amp and ckpt.get("scaler"):
            scaler.load_state_dict(ckpt["scaler"])
        saved = dict(ckpt.get("train", {}))
        train_args.update({k: saved[k] for k in ("seed", "batch", "loss", "w_obj", "w_box", "patience",
                                                  "lr_patience") if k in saved})
        if opts.epochs is not None:
            train_args["epochs"] = opts.epochs
        elif "epochs" in saved:
            train_args["epochs"] = saved["epochs"]
        start_epoch = int(ckpt["epoch"])
        best_val = float(ckpt.get("best_val_loss", math.inf))
        bad_epochs = int(ckpt.get("bad_epochs", 0))
        best_epoch = int(ckpt.get("best_epoch", 0))
        history = list(ckpt.get("history", []))
        _set_rng_state(ckpt["rng"], device)
        if ddp.main:
            info(f"resuming {run} at epoch {start_epoch + 1}")
    seed = int(train_args["seed"])
    batch = int(train_args["batch"])
    epochs = int(train_args["epochs"])
    patience = int(train_args["patience"])
    kind = str(train_args["loss"])
    w_obj, w_box = float(train_args["w_obj"]), float(train_args["w_box"])

    net: torch.nn.Module = model
    if ddp.enabled:
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None)
    if ddp.main:
        info(f"ViTAL preset {cfg.preset}: {count_parameters(model):,} parameters, input {cfg.input_size}, "
             f"{len(train_ds)} train / {len(val_ds)} val images, device {device}"
             + (f" x {ddp.world} processes" if ddp.enabled else "") + f", run {run}")
    w, h = info_.image_size
    stopped_early = False
    if start_epoch >= epochs or (ckpt is not None and bad_epochs >= patience):
        if ddp.main:
            warn(f"{run}: already trained for {start_epoch} epochs (stopping rule met); nothing to do")
        stopped_early = True
    epoch = start_epoch
    for epoch in range(start_epoch + 1, epochs + 1) if not stopped_early else ():
        t0 = time.perf_counter()
        gen = torch.Generator()
        gen.manual_seed(seed * 1_000_003 + epoch)
        if ddp.enabled:
            sampler: Any = DistributedSampler(train_ds, num_replicas=ddp.world, rank=ddp.rank, shuffle=True,
                                              seed=seed)
            sampler.set_epoch(epoch)
        else:
            sampler = RandomSampler(train_ds, generator=gen)
        loader = DataLoader(train_ds, batch_size=batch, sampler=sampler, num_workers=opts.workers,
                            generator=gen, pin_memory=device.type == "cuda",
                            persistent_workers=False)
        net.train()
        sums = np.zeros(3)
        seen = 0
        steps = len(loader)
        for x, t_obj, t_box, _ in progress(loader, steps, f"epoch {epoch}/{epochs}"):
            x = x.to(device, non_blocking=True)
            t_obj = t_obj.to(device)
            t_box = t_box.to(device)
            with _autocast(device, use_amp):
                obj, box = net(x)
            parts = detection_loss(obj.float(), box.float(), t_obj, t_box, kind, w_obj, w_box)
            optimizer.zero_grad(set_to_none=True)
            scaler.scale(parts.total).backward()
            scaler.step(optimizer)
            scaler.update()
            n = x.shape[0]
            sums += n * np.array([parts.total.item(), parts.obj.item(), parts.box.item()])
            seen += n
        train_parts = sums / max(seen, 1)
        if ddp.enabled:
            where = device if device.type == "cuda" else torch.device("cpu")
            t = torch.tensor([*sums, seen], dtype=torch.float64, device=where)
            dist.all_reduce(t)
            train_parts = (t[:3] / t[3]).cpu().numpy()

        row: dict[str, Any] = {}
        if ddp.main:
            obj_all, box_all = predict_arrays(model, val_ds, device, amp=use_amp)
            vparts = detection_loss(obj_all, box_all, torch.from_numpy(val_ds.objectness),
                                    torch.from_numpy(val_ds.boxes), kind, w_obj, w_box)
            preds = predictions_frame(val_labels["image"], obj_all, box_all, w, h)
            metrics = validation_metrics(val_labels, preds)
            row = {"epoch": epoch, "lr": optimizer.param_groups[0]["lr"], "train_loss": float(train_parts[0]),
                   "train_obj_loss": float(train_parts[1]), "train_box_loss": float(train_parts[2]),
                   "val_loss": float(vparts.total), "val_obj_loss": float(vparts.obj),
                   "val_box_loss": float(vparts.box), **metrics}
            val_loss = float(vparts.total)
        else:
            val_loss = 0.0
        val_loss = ddp.broadcast([val_loss])[0]
        scheduler.step(val_loss)
        improved = val_loss < best_val
        if improved:
            best_val, bad_epochs, best_epoch = val_loss, 0, epoch
        else:
            bad_epochs += 1
        if ddp.main:
            row["seconds"] = round(time.perf_counter() - t0, 3)
            history.append(row)
            state = {"config": cfg.to_dict(), "channels": channels, "epoch": epoch,
                     "model": model.state_dict(), "optimizer": optimizer.state_dict(),
                     "scheduler": scheduler.state_dict(), "scaler": scaler.state_dict() if use_amp else {},
                     "rng": _rng_state(device), "best_val_loss": best_val, "bad_epochs": bad_epochs,
                     "best_epoch": best_epoch, "history": history, "train": train_args}
            save_checkpoint(run / "last.pt", state)
            if improved:
                save_checkpoint(run / "best.pt", state)
            write_results(run / "results.csv", history)
            if opts.figures and (epoch % 10 == 0 or epoch == epochs or bad_epochs >= patience):
                plot_results(run / "results.png", history)
            info(f"epoch {epoch}/{epochs}  lr {row['lr']:.2g}  "
                 f"loss {row['train_loss']:.4f}/{row['val_loss']:.4f} "
                 f"(train/val)  acc {row['acc']:.3f}  AP50 {row['ap50']:.3f}  {row['seconds']:.1f} s"
                 + ("  *" if improved else ""))
        ddp.barrier()
        if bad_epochs >= patience:
            stopped_early = True
            if ddp.main:
                info(f"early stopping: no validation-loss improvement for {patience} epochs")
            break
    if ddp.main and opts.figures and history and not (run / "results.png").exists():
        plot_results(run / "results.png", history)
    return {"run": str(run), "epochs": epoch, "best_epoch": best_epoch, "best_val_loss": best_val,
            "stopped_early": stopped_early, "parameters": count_parameters(model),
            "preset": cfg.preset, "last": history[-1] if history else None}
