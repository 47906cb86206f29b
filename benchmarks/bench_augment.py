"""Images per second of artuga's augment vs albumentations 2.0.8, side by side in one run.

Same 160x160 (visual, thermal, LiDAR) images and boxes for both; the ops are
flips (p=0.5 each), salt-and-pepper (0.002 of the pixels), brightness (+-50 %)
and fog (10-90 %):

* per op and for the whole pipeline, in process (the library path), and
* as a whole command on a dataset folder: `artuga augment` in a subprocess vs
  an albumentations script doing the same I/O (read PNG, augment, write PNG,
  write labels.csv) in a subprocess.

    .venv/bin/python benchmarks/bench_augment.py [--images 400] [--copies 4] [--repeat 3]

Prints a table and writes benchmarks/results/augment.json. albumentations is
only a benchmark/dev dependency.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import cv2
import numpy as np

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")  # no network version check on import
warnings.filterwarnings("ignore", message="Got processor for bboxes")
ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "augment.json"


def _albu_pipeline(A, which: str = "all"):
    ops = {
        "hflip": A.HorizontalFlip(p=1.0 if which == "hflip" else 0.5),
        "vflip": A.VerticalFlip(p=1.0 if which == "vflip" else 0.5),
        "brightness": A.RandomBrightnessContrast(brightness_limit=(-0.5, 0.5), contrast_limit=(0.0, 0.0), p=1.0),
        "fog": A.RandomFog(fog_coef_range=(0.1, 0.9), p=1.0),
        "salt_pepper": A.SaltAndPepper(amount=(0.002, 0.002), p=1.0),
    }
    chosen = list(ops.values()) if which == "all" else [ops[which]]
    return A.Compose(chosen, bbox_params=A.BboxParams(format="pascal_voc", label_fields=["labels"]), seed=0)


def _ours_pipeline(which: str = "all"):
    from artuga.augment import AugmentConfig, Pipeline, Step, build_pipeline

    if which == "all":
        return build_pipeline(AugmentConfig(hflip=0.5, vflip=0.5, salt_pepper=0.002, brightness=(-50, 50),
                                            fog=(10, 90), brightness_p=1.0, fog_p=1.0))
    step = {"hflip": Step("hflip"), "vflip": Step("vflip"),
            "brightness": Step("brightness", ranges={"percent": (-50.0, 50.0)}),
            "fog": Step("fog", ranges={"percent": (10.0, 90.0)}),
            "salt_pepper": Step("salt_pepper", params={"amount": 0.002})}[which]
    return Pipeline((step,))


def _images(n: int, seed: int = 0):
    from artuga.augment.demo import demo_image

    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        img, box = demo_image(rng, 160, positive=i % 7 != 0)
        out.append((img, np.array([box]) if box is not None else np.zeros((0, 4))))
    return out


def _rate(fn, images, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for i, (img, b) in enumerate(images):
            fn(i, img, b)
        best = min(best, time.perf_counter() - t0)
    return len(images) / best


def bench_library(images, repeat: int) -> dict:
    import albumentations as A

    rows = {}
    for which in ("hflip", "vflip", "salt_pepper", "brightness", "fog", "all"):
        ours = _ours_pipeline(which)
        albu = _albu_pipeline(A, which)

        def run_ours(i, img, b, ours=ours):
            return ours(img, b, np.random.default_rng([0, i]))

        def run_albu(i, img, b, albu=albu):
            return albu(image=img, bboxes=b, labels=[1] * len(b))

        run_ours(0, *images[0])
        run_albu(0, *images[0])
        rows[which] = {"artuga_ips": _rate(run_ours, images, repeat), "albumentations_ips": _rate(run_albu, images,
                                                                                                 repeat)}
        rows[which]["speedup"] = rows[which]["artuga_ips"] / rows[which]["albumentations_ips"]
    return rows


def albu_folder(data: Path, out: Path, copies: int) -> None:
    """The albumentations equivalent of `artuga augment` (same reads, writes and labels.csv)."""
    import albumentations as A
    import pandas as pd

    pipe = _albu_pipeline(A)
    df = pd.read_csv(data / "labels.csv")
    (out / "images").mkdir(parents=True)
    rows = []
    for rec in df.to_dict("records"):
        raw = (data / rec["image"]).read_bytes()
        (out / rec["image"]).write_bytes(raw)
        rows.append(rec)
        if rec.get("split", "train") != "train":
            continue
        img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED)
        box = np.array([[rec["xmin"], rec["ymin"], rec["xmax"], rec["ymax"]]], dtype=float)
        boxes = box if np.isfinite(box).all() else np.zeros((0, 4))
        for k in range(1, copies + 1):
            res = pipe(image=img, bboxes=boxes, labels=[1] * len(boxes))
            name = rec["image"].replace(".png", f"_aug{k}.png")
            ok, buf = cv2.imencode(".png", res["image"])
            (out / name).write_bytes(buf.tobytes())
            b = np.asarray(res["bboxes"], dtype=float).reshape(-1, 4)
            b = b[0] if len(b) else [np.nan] * 4
            rows.append({**rec, "image": name, "xmin": b[0], "ymin": b[1], "xmax": b[2], "ymax": b[3],
                         "source": rec["image"], "ops": "albumentations"})
    pd.DataFrame(rows).to_csv(out / "labels.csv", index=False, float_format="%.4f")


def bench_command(n_images: int, copies: int, repeat: int) -> dict:
    from artuga.augment.demo import make_demo_dataset

    artuga = str(Path(sys.executable).with_name("artuga"))
    with tempfile.TemporaryDirectory() as tmp:
        data = make_demo_dataset(Path(tmp) / "dataset", n=n_images, size=160, seed=0)
        import pandas as pd

        n_train = int((pd.read_csv(data / "labels.csv")["split"] == "train").sum())
        made = n_train * copies
        common = ["--copies", str(copies), "--hflip", "0.5", "--vflip", "0.5", "--salt-pepper", "0.002",
                  "--brightness=-50-50", "--fog", "10-90", "--quiet"]
        cmds = {
            "artuga_w1": [artuga, "augment", "--data", str(data), *common, "--workers", "1"],
            "artuga_w2": [artuga, "augment", "--data", str(data), *common, "--workers", "2"],
            "albumentations": [sys.executable, __file__, "--albu-folder", str(data), "OUT", str(copies)],
        }
        result = {"images_in": n_images, "train_images": n_train, "copies_written": made}
        for name, cmd in cmds.items():
            best = float("inf")
            for r in range(repeat):
                out = Path(tmp) / f"{name}_{r}"
                argv = [str(out) if a == "OUT" else a for a in cmd]
                if name.startswith("artuga"):
                    argv += ["--out", str(out)]
                t0 = time.perf_counter()
                subprocess.run(argv, check=True, capture_output=True)
                best = min(best, time.perf_counter() - t0)
            result[f"{name}_seconds"] = best
            result[f"{name}_ips"] = made / best
        result["speedup_w1"] = result["artuga_w1_ips"] / result["albumentations_ips"]
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=400)
    ap.add_argument("--copies", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--albu-folder", nargs=3, metavar=("DATA", "OUT", "COPIES"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.albu_folder:
        albu_folder(Path(args.albu_folder[0]), Path(args.albu_folder[1]), int(args.albu_folder[2]))
        return
    import albumentations as A

    images = _images(args.images)
    lib = bench_library(images, args.repeat)
    cmd = bench_command(min(args.images, 200), args.copies, max(1, args.repeat - 1))
    print(f"library path, {len(images)} images 160x160x3, images/s (best of {args.repeat}):")
    print(f"  {'op':<12} {'artuga':>10} {'albumentations':>15} {'speedup':>8}")
    for op, r in lib.items():
        print(f"  {op:<12} {r['artuga_ips']:>10.0f} {r['albumentations_ips']:>15.0f} {r['speedup']:>7.1f}x")
    print(f"whole command, {cmd['images_in']} images in, {cmd['copies_written']} copies written, "
          "copies/s incl. process start, PNG read/write:")
    print(f"  artuga augment --workers 1  {cmd['artuga_w1_ips']:>8.0f}  ({cmd['artuga_w1_seconds']:.2f} s)")
    print(f"  artuga augment --workers 2  {cmd['artuga_w2_ips']:>8.0f}  ({cmd['artuga_w2_seconds']:.2f} s)")
    print(f"  albumentations script       {cmd['albumentations_ips']:>8.0f}  ({cmd['albumentations_seconds']:.2f} s)")
    print(f"  speedup (workers 1): {cmd['speedup_w1']:.1f}x")
    payload = {"library": lib, "command": cmd,
               "ops": "hflip p=0.5, vflip p=0.5, salt-and-pepper 0.002, brightness +-50 %, fog 10-90 %",
               "albumentations": A.__version__, "numpy": np.__version__, "opencv": cv2.__version__,
               "python": platform.python_version(), "cpus": os.cpu_count(), "machine": platform.machine(),
               "note": "taken on a shared machine under load; rerun for clean numbers"}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(payload, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {RESULTS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
