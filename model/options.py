"""The options of `artuga train`, `predict` and `eval --model`, each default declared once.

Plain dataclasses that import neither torch nor numpy: the command modules take their
option defaults from here (``typer.Option(TrainOptions.batch, ...)``) while `artuga --help`
stays fast, and the library functions take the same objects.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from artuga.model.runs import TRAIN_ROOT

#: The dataset folder `artuga fuse` writes by default, and what train/predict/eval read without --data.
DEFAULT_DATA = Path("dataset")
PRESETS = ("auto", "tiny", "paper", "tiny-vit")  # tiny-vit: Table IV's plain-ViT control (model/vit_plain.py)
FOCAL_ALPHA = 0.25  # the paper's (Lin et al. 2017): the focal loss's weight of positives, negatives 1 - alpha
#: Default epochs per preset: the paper's 200; tiny is sized to train the 914-frame recipe
#: (about 6900 augmented images at 96x96) in under 20 minutes on a 2-core CPU.
DEFAULT_EPOCHS = {"paper": 200, "tiny": 8, "tiny-vit": 8}
SPLIT_CHOICES = ("train", "val", "test", "all")
#: cosine: lr * (1 + cos(pi e / E)) / 2 after epoch e of E; plateau: the paper's ReduceLROnPlateau
#: on the validation loss (docs/model.md#learning-rate-schedule).
LR_SCHEDULES = ("cosine", "plateau")
#: Default schedule per preset: the paper's for its 200 epochs; cosine where the preset's few
#: epochs never reach the plateau scheduler's patience (measured better: docs/model.md).
DEFAULT_LR_SCHEDULE = {"paper": "plateau", "tiny": "cosine", "tiny-vit": "cosine"}


def default_lr_schedule(preset: str) -> str:
    """The schedule `artuga train` uses for a (resolved) preset without --lr-schedule."""
    return DEFAULT_LR_SCHEDULE.get(preset, "plateau")


@dataclass
class TrainOptions:
    """`artuga train` (artuga.model.train.train)."""

    data: Path | None = None         # None: DEFAULT_DATA, or with resume the run's own dataset
    out: Path | None = None
    preset: str = "auto"             # auto: paper on a GPU, tiny on CPU
    epochs: int | None = None        # None: DEFAULT_EPOCHS of the preset, or the resumed run's value
    batch: int = 16
    lr: float = 3e-4
    patience: int = 30
    lr_patience: int = 10
    resume: bool = False
    seed: int = 0
    device: str = "auto"
    workers: int = 0
    loss: str = "ciou"
    lr_schedule: str | None = None   # LR_SCHEDULES; None: DEFAULT_LR_SCHEDULE of the preset, or the resumed run's
    focal_alpha: float = FOCAL_ALPHA  # focal loss weight of positives (-1: no weighting)
    w_obj: float = 1.0
    w_box: float = 1.0
    amp: bool = True
    overrides: dict[str, Any] = field(default_factory=dict)  # input_size, widths, depth, heads, embed_dim
    runs_root: Path = TRAIN_ROOT
    figures: bool = True
    threads: int | None = None       # torch intra-op threads (None: torch's default; with resume the run's)
    switch_data: bool = False        # resume on a --data other than the run's own


@dataclass
class PredictOptions:
    """`artuga predict` (artuga.model.predict): a checkpoint or an ONNX model over a dataset or a capture."""

    model: Path | None = None        # a checkpoint written by `artuga train`
    onnx: Path | None = None         # or an exported ONNX model (ONNX Runtime)
    data: Path | None = None         # a fused dataset -> predictions.csv
    capture: Path | None = None      # or a raw capture, fused on the fly -> detections.csv
    split: str = "all"
    out: Path = Path("predictions.csv")
    disable: Sequence[str] = ()      # modalities zeroed before inference
    device: str = "auto"
    batch: int = 64


@dataclass
class ModelEvalOptions:
    """`artuga eval --model` (artuga.model.evaluation.evaluate_model)."""

    model: Path | None = None        # None: best.pt of the latest run under runs/train
    data: Path | None = None         # None: ./dataset
    split: str | None = None         # None: test, or all when labels.csv has no test row
    disable: str | None = None       # 'lidar,thermal'
    ablation: bool = False
    weather: bool = False
    out: Path | None = None          # None: runs/eval/exp (ablation, weather)
    seed: int = 0
    batch: int = 64
    device: str = "auto"
    samples: int = 4
    threads: int | None = None
    altitude: Path | None = None
    bands: str | None = None


@dataclass
class ExportOptions:
    """`artuga export` (artuga.model.export.export_onnx)."""

    opset: int = 17                  # TorchScript exporter; the graph is checked with onnx.checker


@dataclass
class BenchOptions:
    """`artuga bench` (artuga.model.bench.run_bench)."""

    preset: str = "paper"
    runs: int = 20                   # timed batch-1 runs, median reported
    batch_runs: int = 3              # timed batch-16 runs
    onnx: bool = True                # also time ONNX Runtime (skipped, and said, when it cannot be imported)
    include_baseline: bool = True    # also time ViT-B/16
    warmup: int = 3
    threads: int | None = None
