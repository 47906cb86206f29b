"""Training ViTAL with the paper's recipe (docs/model.md): AdamW, a learning-rate schedule, early stopping.

The schedule is the preset's unless ``lr_schedule`` names one (artuga.model.options.default_lr_schedule):
cosine decay over the epochs for tiny and tiny-vit, the paper's ReduceLROnPlateau on the validation
loss for paper.

``train(TrainOptions)`` writes into RUNDIR:

    results.csv  one row per epoch (epoch, lr, train/val loss parts, acc_obj, acc_box, acc, tpr,
                 ap50, ap50_95 on the validation split, seconds)
    results.png  curves of losses, accuracies, AP and learning rate
    last.pt      checkpoint after every epoch (model, optimizer, scheduler, scaler, RNG, epoch, history)
    best.pt      checkpoint of the epoch with the lowest validation loss

``--resume`` reloads last.pt and continues exactly: the shuffling of epoch e depends only on
(seed, e), dropout draws on the saved torch RNG state, so on CPU 2 epochs straight and
1 epoch + resume 1 epoch give the same weights. Several processes (``torchrun``) train with
DistributedDataParallel on global batches of ``batch x WORLD_SIZE`` split into per-rank shares,
with synced BatchNorm, global-batch dropout masks and loss normalisers
(artuga.model.distributed), so they equal one process at that batch within float noise;
rank 0 validates and writes.

SIGTERM (also the one a dying parent sends, ARTUGA_DIE_WITH_PARENT) ends a batch or the
validation pass at once (``artuga.core.workers.interruptible``: they write nothing); anywhere
else it raises ``Terminated`` at the next Python step, so a checkpoint being written is
removed, not left half-written.

This module only trains: the options are artuga.model.options.TrainOptions, the run folder
comes from artuga.model.runs, the device and process group from artuga.model.device, the
validation predictions from the one inference path (artuga.model.inference), results.csv
and results.png from artuga.model.results.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from artuga.core.console import info, warn
from artuga.core.errors import DataError, OutputError, UsageError
from artuga.core.workers import interruptible
from artuga.fusion.thermal import dataset_mapping
from artuga.model.checkpoint import config_of, load_checkpoint, save_checkpoint, train_args_of
from artuga.model.data import FusedDataset, check_training_data
from artuga.model.device import Distributed, autocast, pick_device, rng_state, set_rng_state
from artuga.model.distributed import StepShare, prepare_model, rank_loader
from artuga.model.inference import Detections, forward
from artuga.model.losses import BOX_LOSSES, detection_loss, detection_loss_share
from artuga.model.optim import AdamW
from artuga.model.options import DEFAULT_DATA, DEFAULT_EPOCHS, LR_SCHEDULES, TrainOptions, default_lr_schedule
from artuga.model.results import RESULTS_COLUMNS, plot_results, validation_metrics, write_results
from artuga.model.runs import train_run_dir
from artuga.model.vit_plain import build_model
from artuga.model.vital import ViTALConfig, count_parameters, preset_config
from torch.utils.data import DataLoader, RandomSampler

__all__ = ["DEFAULT_EPOCHS", "RESULTS_COLUMNS", "TrainOptions", "train"]

ProgressFn = Callable[[Iterable[Any], int, str], Iterator[Any]]


def _resolve_config(opts: TrainOptions, device: torch.device) -> ViTALConfig:
    preset = opts.preset
    if preset == "auto":
        preset = "tiny" if device.type == "cpu" else "paper"
    try:
        return preset_config(preset, **opts.overrides)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc


def _plain_progress(items: Iterable[Any], total: int, description: str) -> Iterator[Any]:
    yield from items


def train(opts: TrainOptions, progress: ProgressFn | None = None) -> dict[str, Any]:
    """Train (or resume) ViTAL; returns a summary dict (run dir, epochs, best epoch, last row)."""
    progress = progress or _plain_progress
    if opts.loss not in BOX_LOSSES:
        raise UsageError(f"--loss must be one of {', '.join(BOX_LOSSES)}, got {opts.loss!r}")
    if opts.lr_schedule is not None and opts.lr_schedule not in LR_SCHEDULES:
        raise UsageError(f"--lr-schedule must be one of {', '.join(LR_SCHEDULES)}, got {opts.lr_schedule!r}")
    if not (0.0 <= opts.focal_alpha <= 1.0 or opts.focal_alpha == -1.0):
        raise UsageError(f"--focal-alpha must be in [0, 1], or -1 for no weighting (got {opts.focal_alpha!r})")
    if opts.batch < 1 or opts.lr <= 0 or opts.patience < 1:
        raise UsageError("--batch and --patience must be >= 1 and --lr > 0")
    if opts.switch_data and not opts.resume:
        raise UsageError("--switch-data goes with --resume")
    if opts.threads:
        torch.set_num_threads(opts.threads)
    device = pick_device(opts.device)
    ddp = Distributed(device)
    device = ddp.device
    try:
        return _train(opts, device, ddp, progress)
    finally:
        ddp.close()


def _scheduler(optimizer: torch.optim.Optimizer, kind: str, lr_patience: int,
               epochs: Callable[[], int]) -> Any:
    """The paper's ReduceLROnPlateau, or a cosine decay stepped once per epoch that reads the run's
    epoch count when it steps (a resume with more --epochs stretches the rest of the curve)."""
    if kind == "cosine":
        return torch.optim.lr_scheduler.LambdaLR(
            optimizer, lambda e: 0.5 * (1.0 + math.cos(math.pi * min(e, epochs()) / max(epochs(), 1))))
    return torch.optim.lr_scheduler.ReduceLROnPlateau(optimizer, mode="min", factor=0.1, patience=lr_patience,
                                                      threshold=0.05, min_lr=1e-6)


def _resume_data(opts: TrainOptions, ckpt: dict[str, Any], where: Path) -> Path:
    """The dataset a resumed run continues on: its own, unless --data names another and switch_data."""
    saved = train_args_of(ckpt).get("data")
    if opts.data is None:
        if saved is None:
            raise DataError("the run does not record its dataset: give --data", where)
        return Path(saved)
    if saved is not None and Path(saved).resolve() != Path(opts.data).resolve() and not opts.switch_data:
        raise UsageError(f"{where}: the run was trained on {saved}, not {opts.data} (leave --data out to "
                         f"continue on its own dataset, or add --switch-data to continue on {opts.data})")
    return Path(opts.data)


def _train(opts: TrainOptions, device: torch.device, ddp: Distributed, progress: ProgressFn) -> dict[str, Any]:
    ckpt: dict[str, Any] | None = None
    if opts.resume:
        run = train_run_dir(opts.out, True, opts.runs_root)
        explicit = None if opts.preset == "auto" else opts.preset
        ckpt = load_checkpoint(run / "last.pt", "cpu", expect_preset=explicit)
        data = _resume_data(opts, ckpt, run / "last.pt")
        info_, labels = check_training_data(data)
    else:
        data = Path(opts.data) if opts.data is not None else DEFAULT_DATA
        info_, labels = check_training_data(data)
        run = train_run_dir(opts.out, False, opts.runs_root)
    if ckpt is not None:
        cfg = config_of(ckpt)
        if opts.overrides:
            wanted = preset_config(cfg.preset, **opts.overrides)
            if wanted.to_dict() != cfg.to_dict():
                raise UsageError(f"{run / 'last.pt'}: the model overrides differ from the run being resumed")
        channels = list(ckpt.get("channels", info_.channels))
    else:
        cfg = _resolve_config(opts, device)
        channels = list(info_.channels)
    thermal = dataset_mapping(info_.extra, Path(data) / "dataset.yaml")  # predict/eval apply the same
    train_labels = labels[labels["split"] == "train"]
    val_labels = labels[labels["split"] == "val"].reset_index(drop=True)
    train_ds = FusedDataset(data, "train", cfg.input_size, channels, labels=train_labels, info=info_)
    val_ds = FusedDataset(data, "val", cfg.input_size, channels, labels=val_labels, info=info_)
    if ddp.main:
        try:
            run.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot create the run folder ({exc.strerror or exc})", run) from exc
    ddp.barrier()

    torch.manual_seed(opts.seed)
    model = build_model(cfg).to(device)
    share = StepShare()  # this rank's part of each global batch (several ranks only)
    if ddp.enabled:
        prepare_model(model, share)
    optimizer = AdamW(model.parameters(), lr=opts.lr, betas=(0.9, 0.999), eps=1e-8, weight_decay=0.01)
    use_amp = opts.amp and device.type == "cuda"
    scaler = torch.amp.GradScaler("cuda", enabled=use_amp)
    history: list[dict[str, Any]] = []
    start_epoch = 0
    best_val, bad_epochs, best_epoch = math.inf, 0, 0
    train_args = {"seed": opts.seed, "batch": opts.batch, "lr": opts.lr, "patience": opts.patience,
                  "lr_patience": opts.lr_patience, "loss": opts.loss,
                  "focal_alpha": opts.focal_alpha, "w_obj": opts.w_obj,
                  "w_box": opts.w_box,
                  "epochs": opts.epochs if opts.epochs is not None else DEFAULT_EPOCHS.get(cfg.preset, 200),
                  "data": str(data.resolve()), "threads": opts.threads,
                  "lr_schedule": opts.lr_schedule or default_lr_schedule(cfg.preset)}
    saved = train_args_of(ckpt) if ckpt is not None else {}
    if ckpt is not None:  # the schedule is the run's own: chosen when it started
        train_args["lr_schedule"] = str(saved["lr_schedule"])
    scheduler = _scheduler(optimizer, str(train_args["lr_schedule"]), opts.lr_patience,
                           lambda: int(train_args["epochs"]))
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        scheduler.load_state_dict(ckpt["scheduler"])
        if use_amp and ckpt.get("scaler"):
            scaler.load_state_dict(ckpt["scaler"])
        train_args.update({k: saved[k] for k in ("seed", "batch", "loss", "w_obj", "w_box", "patience",
                                                  "lr_patience") if k in saved})
        train_args["focal_alpha"] = float(saved["focal_alpha"])
        if opts.threads is None and saved.get("threads"):  # float sums depend on it: same threads, same bits
            train_args["threads"] = int(saved["threads"])
            torch.set_num_threads(train_args["threads"])
        if opts.epochs is not None:
            train_args["epochs"] = opts.epochs
        elif "epochs" in saved:
            train_args["epochs"] = saved["epochs"]
        if train_args["lr_schedule"] == "cosine":  # the curve at this epoch with the (maybe new) epoch count
            for group, base, lam in zip(optimizer.param_groups, scheduler.base_lrs, scheduler.lr_lambdas, strict=True):
                group["lr"] = base * lam(scheduler.last_epoch)
        start_epoch = int(ckpt["epoch"])
        best_val = float(ckpt.get("best_val_loss", math.inf))
        bad_epochs = int(ckpt.get("bad_epochs", 0))
        best_epoch = int(ckpt.get("best_epoch", 0))
        history = list(ckpt.get("history", []))
        set_rng_state(ckpt["rng"], device)
        if ddp.main:
            info(f"resuming {run} at epoch {start_epoch + 1}")
    seed = int(train_args["seed"])
    batch = int(train_args["batch"])
    epochs = int(train_args["epochs"])
    patience = int(train_args["patience"])
    kind = str(train_args["loss"])
    w_obj, w_box = float(train_args["w_obj"]), float(train_args["w_box"])
    alpha = float(train_args["focal_alpha"])

    net = ddp.wrap(model)
    if ddp.main:
        name = "ViTAL" if cfg.arch == "vital" else "plain ViT"
        info(f"{name} preset {cfg.preset}: {count_parameters(model):,} parameters, input {cfg.input_size}, "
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
            loader = rank_loader(train_ds, batch, ddp.world, ddp.rank, gen, opts.workers, device.type == "cuda")
        else:
            loader = DataLoader(train_ds, batch_size=batch, sampler=RandomSampler(train_ds, generator=gen),
                                num_workers=opts.workers, generator=gen, pin_memory=device.type == "cuda",
                                persistent_workers=False)
        net.train()
        sums = np.zeros(3)
        seen = 0
        steps = len(loader)
        for x, t_obj, t_box, _ in progress(loader, steps, f"epoch {epoch}/{epochs}"):
            with interruptible():  # SIGTERM mid-batch ends the process now, not after the backward pass
                x = x.to(device, non_blocking=True)
                t_obj = t_obj.to(device)
                t_box = t_box.to(device)
                if ddp.enabled:
                    counts = ddp.gather([float(x.shape[0]), float((t_obj > 0.5).sum())])
                    share.update([c[0] for c in counts], [c[1] for c in counts], ddp.rank)
                with autocast(device, use_amp):
                    obj, box = net(x)
                if ddp.enabled:  # DDP averages the ranks' gradients: world x each share sums to the batch's
                    parts = detection_loss_share(obj.float(), box.float(), t_obj, t_box, share.total,
                                                 share.positives, kind, w_obj, w_box, alpha)
                    loss = parts.total * ddp.world
                else:
                    parts = detection_loss(obj.float(), box.float(), t_obj, t_box, kind, w_obj, w_box, alpha)
                    loss = parts.total
                optimizer.zero_grad(set_to_none=True)
                scaler.scale(loss).backward()
                scaler.step(optimizer)
                scaler.update()
            n = share.total if ddp.enabled else x.shape[0]  # the images of the (global) batch
            sums += n * np.array([parts.total.item(), parts.obj.item(), parts.box.item()])
            seen += n
        train_parts = sums / max(seen, 1)
        if ddp.enabled:  # each rank's parts are its shares of the batch losses: they sum to them
            train_parts = np.array(ddp.all_sum(list(sums))) / max(seen, 1)

        row: dict[str, Any] = {}
        if ddp.main:
            with interruptible():
                obj_all, box_all = forward(model, val_ds.images, device, amp=use_amp)
                vparts = detection_loss(obj_all, box_all, torch.from_numpy(val_ds.objectness),
                                        torch.from_numpy(val_ds.boxes), kind, w_obj, w_box, alpha)
            preds = Detections.from_logits(obj_all, box_all, w, h).arrays(val_labels["image"].tolist())
            metrics = validation_metrics(val_labels, preds)
            row = {"epoch": epoch, "lr": optimizer.param_groups[0]["lr"], "train_loss": float(train_parts[0]),
                   "train_obj_loss": float(train_parts[1]), "train_box_loss": float(train_parts[2]),
                   "val_loss": float(vparts.total), "val_obj_loss": float(vparts.obj),
                   "val_box_loss": float(vparts.box), **metrics}
            val_loss = float(vparts.total)
        else:
            val_loss = 0.0
        val_loss = ddp.broadcast([val_loss])[0]
        if train_args["lr_schedule"] == "plateau":
            scheduler.step(val_loss)
        else:
            scheduler.step()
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
                     "rng": rng_state(device), "best_val_loss": best_val, "bad_epochs": bad_epochs,
                     "best_epoch": best_epoch, "history": history, "train": train_args,
                     "thermal": thermal.to_dict()}
            # last.pt is written last: it is what --resume continues from, so a run killed before
            # it redoes this epoch, and one killed after it has best.pt and results.csv up to date
            if improved:
                save_checkpoint(run / "best.pt", state)
            write_results(run / "results.csv", history)
            if opts.figures and (epoch % 10 == 0 or epoch == epochs or bad_epochs >= patience):
                plot_results(run / "results.png", history)
            save_checkpoint(run / "last.pt", state)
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
