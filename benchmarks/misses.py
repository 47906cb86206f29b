"""bench_robustness.py's miss analysis: which held-out positives a row misses (and which negatives
pass), what those frames are, and what each sensor still shows of the marker there.

:func:`heldout_facts` and :func:`outcomes` count the misses by what the frame is (altitude, box
size, heated elements in view; synth's scene.csv). :func:`condition_signals` says what survives an
evaluation condition in each positive's box: the
images are rendered exactly as ``artuga eval`` fed them (the same condition, seed and row keys,
:func:`artuga.model.evaluation.conditions.condition_images`), and inside each ground-truth box

* ``lidar_returns``: LiDAR pixels with a return (the ground returns too), and ``lidar_kept``: the share of the clean
  image's returns there that are still returns (fog thins them, and adds near false returns),
* ``thermal_peak``: the hottest box pixel above the frame's median (grey levels; the heated
  elements stand out by this much),
* ``visual_contrast``: the standard deviation of the visual channel in the box (the ArUco
  pattern's black and white; fog pulls it towards the airlight).

Also usable alone, on a benchmark work folder's run:

    python benchmarks/misses.py WORK/heldout WORK/run_vital_s0 fog90-100 [--seed 0]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def heldout_facts(heldout: Path, capture: Path) -> tuple[Any, Any]:
    """The held-out frames' truth, positives and negatives, indexed by image.

    Positives: altitude, visible fraction, lighting, heated elements in view and LiDAR returns on
    the pad (synth's scene.csv), box size, and whether the box shows any heat above the frame
    (hottest box pixel - frame median of the thermal channel, grey levels). Negatives: intent
    (out_of_view / covered), lighting and synth's decoys."""
    import cv2
    import numpy as np
    import pandas as pd

    labels = pd.read_csv(heldout / "labels.csv")
    labels["frame"] = [Path(p).stem for p in labels["image"]]
    scene = pd.read_csv(capture / "scene.csv", dtype={"frame": str}, keep_default_na=False)
    frames = pd.read_csv(capture / "frames.csv", dtype={"frame": str})
    table = labels.merge(scene, on="frame").merge(frames, on="frame").set_index("image")
    pos, negs = table[table["objectness"] == 1].copy(), table[table["objectness"] == 0]
    heat = []
    for image, r in pos.iterrows():
        t = cv2.imread(str(heldout / image), cv2.IMREAD_UNCHANGED)[..., 1].astype(float)
        box = t[int(r.ymin):int(np.ceil(r.ymax)), int(r.xmin):int(np.ceil(r.xmax))]
        heat.append(float(box.max() - np.median(t[t > 0])) if box.size and (t > 0).any() else 0.0)
    pos["box_heat"] = heat
    pos["box_side_px"] = np.sqrt((pos["xmax"] - pos["xmin"]) * (pos["ymax"] - pos["ymin"]))  # of the 160 px image
    return pos, negs


def negative_breakdown(rows: Any) -> dict[str, int]:
    """What a set of held-out negatives shows: a printed look-alike in view, night, a covered marker."""
    return {"lookalike_in_view": int(rows["decoys"].str.contains("lookalike").sum()),
            "night": int((rows["lighting"] == "night").sum()),
            "covered": int((rows["intent"] == "covered").sum())}


#: Thermal grey levels above the frame median below which a box shows no heat (ambient mode:
#: 10 levels = 1.6 K; the heated elements are 15-45 K above the air).
NO_HEAT_LEVELS = 10


def breakdown(rows: Any) -> dict[str, int]:
    """What a set of held-out positives shows: counts by altitude, visibility, lighting, heat, heated
    elements in view (0, 1, 2 or more of the five) and box size (sqrt of its area in fused pixels),
    the fewest LiDAR returns on a pad, the median and the largest box."""
    return {"visible_under_half": int((rows["visible_fraction"] < 0.5).sum()),
            "below_3m": int((rows["altitude_m"] < 3).sum()),
            "above_7m": int((rows["altitude_m"] > 7).sum()),
            "night": int((rows["lighting"] == "night").sum()),
            "box_without_heat": int((rows["box_heat"] < NO_HEAT_LEVELS).sum()),
            "heaters_in_view_0": int((rows["heaters_in_view"] == 0).sum()),
            "heaters_in_view_1": int((rows["heaters_in_view"] == 1).sum()),
            "heaters_in_view_2_plus": int((rows["heaters_in_view"] >= 2).sum()),
            "box_side_under_50px": int((rows["box_side_px"] < 50).sum()),
            "box_side_px_median": round(float(rows["box_side_px"].median()), 1) if len(rows) else 0.0,
            "box_side_px_max": round(float(rows["box_side_px"].max()), 1) if len(rows) else 0.0,
            "lidar_pad_points_min": int(rows["lidar_pad_points"].min()) if len(rows) else 0}


def scores_of(csv: Path) -> Any:
    """The score per image (a Series indexed by image) of one of eval's predictions/<row>.csv."""
    import pandas as pd

    return pd.read_csv(csv).set_index("image")["score"]


def weather_condition(weather: str) -> Any:
    """The evaluation Condition of weather key ``weather`` (e.g. 'fog90-100'; its slug names the CSV)."""
    from artuga.model.evaluation.conditions import weather_conditions

    return next(c for c in weather_conditions() if c.weather == weather)


def outcomes(run: Path, mode: str, facts: Any, negs: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """Per row (from eval's predictions): positives scored below 0.5 and negatives scored 0.5 or more,
    each split by what the frame shows."""
    missed, passed = {}, {}
    for csv in sorted((run / f"eval_{mode}" / "predictions").glob("*.csv")):
        score = scores_of(csv)
        miss = facts[score.reindex(facts.index).to_numpy() < 0.5]
        fp = negs[score.reindex(negs.index).to_numpy() >= 0.5]
        missed[csv.stem] = {"missed": len(miss), "of": len(facts), **breakdown(miss)}
        passed[csv.stem] = {"false_positives": len(fp), "of": len(negs), **negative_breakdown(fp)}
    return missed, passed


SIGNALS = ("box_side_px", "lidar_returns", "lidar_kept", "thermal_peak", "visual_contrast")


def box_signals(clean: Any, seen: Any, box: Any, channels: list[str]) -> dict[str, float]:
    """The SIGNALS of one positive: clean and seen ``(H, W, 3)`` uint8 images, box float xyxy (fused px)."""
    import numpy as np

    x0, y0 = max(int(box[0]), 0), max(int(box[1]), 0)
    x1, y1 = int(np.ceil(box[2])), int(np.ceil(box[3]))
    from artuga.augment.channels import channel_index

    li, ti, vi = (channel_index(channels, c) for c in ("lidar", "thermal", "visual"))
    crop, clean_crop = seen[y0:y1, x0:x1], clean[y0:y1, x0:x1]
    clean_returns = clean_crop[..., li] > 0
    thermal = seen[..., ti].astype(np.float64)
    return {"box_side_px": float(np.sqrt((box[2] - box[0]) * (box[3] - box[1]))),
            "lidar_returns": int((crop[..., li] > 0).sum()),
            "lidar_kept": float((crop[..., li][clean_returns] > 0).mean()) if clean_returns.any() else 0.0,
            "thermal_peak": float(crop[..., ti].max() - np.median(thermal)) if crop.size else 0.0,
            "visual_contrast": float(crop[..., vi].astype(np.float64).std()) if crop.size else 0.0}


def condition_signals(heldout: Path, weather: str, seed: int = 0) -> Any:
    """Per positive of ``heldout`` (all splits), the SIGNALS under weather condition ``weather``
    (a key of artuga.augment.CONDITIONS, e.g. 'fog90-100'): a DataFrame indexed by image."""
    import numpy as np
    import pandas as pd
    from artuga.model.evaluation.conditions import condition_images, load_split

    ev = load_split(heldout, "all")
    cond = weather_condition(weather)
    rows = np.flatnonzero(ev.labels["objectness"].to_numpy() == 1)
    seen = condition_images(ev, cond, seed, cond.rng_index, rows=rows.tolist())
    boxes = ev.labels[["xmin", "ymin", "xmax", "ymax"]].to_numpy(dtype=np.float64)
    out = [box_signals(ev.images[r], seen[j], boxes[r], ev.channels) for j, r in enumerate(rows)]
    return pd.DataFrame(out, index=[str(ev.labels["image"].iloc[r]) for r in rows])


def missed_against_found(signals: Any, scores: Any) -> dict[str, Any]:
    """Median of each signal over the missed positives (score < 0.5) and over the found ones,
    the misses one by one, and the found positives as small as the largest miss."""
    missed = scores.reindex(signals.index).to_numpy() < 0.5
    m, f = signals[missed], signals[~missed]
    small = f[f["box_side_px"] <= (m["box_side_px"].max() if len(m) else 0)]

    def med(t: Any) -> dict[str, float]:
        return {k: round(float(t[k].median()), 2) for k in SIGNALS} if len(t) else {}

    return {"missed": int(missed.sum()), "of": len(signals), "missed_median": med(m), "found_median": med(f),
            "found_as_small_n": len(small), "found_as_small_median": med(small),
            "misses": {img: {k: round(float(v), 2) for k, v in r.items()} for img, r in m.iterrows()}}


def weather_report(run: Path, signals: Any, weather: str) -> dict[str, Any]:
    """:func:`missed_against_found` for ``run``'s predictions under ``weather`` (``signals`` from
    :func:`condition_signals`), and how many of those misses the same model finds with thermal alone."""
    got = missed_against_found(signals, scores_of(run / "eval_weather" / "predictions"
                                                  / f"{weather_condition(weather).slug}.csv"))
    alone = scores_of(run / "eval_ablation" / "predictions" / "thermal.csv")
    got["misses_found_with_thermal_alone"] = int((alone.reindex(list(got["misses"])) >= 0.5).sum())
    return got


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("heldout", type=Path)
    ap.add_argument("run", type=Path, help="a run folder with eval_weather/ and eval_ablation/ predictions")
    ap.add_argument("weather", help="condition key, e.g. fog90-100")
    ap.add_argument("--seed", type=int, default=0, help="the eval --seed the predictions came from")
    a = ap.parse_args()
    print(json.dumps(weather_report(a.run, condition_signals(a.heldout, a.weather, a.seed), a.weather), indent=1))


if __name__ == "__main__":
    main()
