"""`land --replay` with the state filter against none, on recordings of simulated flights (docs/lander.md#replay).

    python benchmarks/bench_replay_filter.py [--flights 100] [--miss 0.2 --miss 0.4] [--bridge 3]
        [--pixel-noise 2] [--altimeter-noise 0.05] [--out replay_filter]

The recordings: --flights landings of `artuga land train`'s default policy (seed 0) in the simulator
(RTK-like state, no wind), from starts at 3-8 m with the pad in the default rig's view (TEST_SEED). At
every decision the true position gives a detections.csv row: the pad's pixel through the rig's visual
camera plus Gaussian pixel noise, the altitude plus altimeter noise, score 0.95; then each row's
detection is dropped with probability --miss (its box and score left empty), independently. Each
recording is replayed with the filter (--bridge) and without it: the share of rows with a state (the
policy acts) and the horizontal error of that state against the true position, for the observed and
the predicted rows, and the share of the rows with a state whose action is the one the flight took. Writes
benchmarks/results/<out>.json.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_closed_loop import TEST_SEED, default_policy  # noqa: E402
from machine import machine_info, write_result  # noqa: E402


def recordings(policy, flights: int, miss: float, pixel_noise: float, altimeter_noise: float):
    """Per flight: (detections rows as a DataFrame, (N, 3) true positions, the flight's N actions)."""
    import pandas as pd
    from artuga.datasets.synth.rig import default_rig
    from artuga.model.lander.flight import FlightOptions, simulate
    from artuga.model.lander.grid import ACTION_NAMES, state_to_pixel
    from artuga.model.lander.perception import sample_view_starts

    cam = default_rig().visual
    starts = sample_view_starts(flights, np.random.default_rng([TEST_SEED, 2**31 - 1]), (3.0, 8.0), cam.K,
                                cam.width, cam.height)
    trials = simulate(policy, flights, FlightOptions(), TEST_SEED, starts=starts)
    rng = np.random.default_rng([TEST_SEED, int(round(miss * 1000))])
    out = []
    for trial in trials:
        log = [e for e in trial.log if "action" in e and "safe" not in e]
        truth = np.array([e["position"] for e in log])
        uv = state_to_pixel(truth, cam.K) + rng.normal(0.0, pixel_noise, (len(log), 2))
        seen = (rng.random(len(log)) >= miss) & (uv[:, 0] > 20) & (uv[:, 0] < cam.width - 20) \
            & (uv[:, 1] > 20) & (uv[:, 1] < cam.height - 20)
        box = np.where(seen[:, None], np.concatenate([uv - 20, uv + 20], 1), np.nan)
        det = pd.DataFrame({"frame": [f"{k:06d}" for k in range(len(log))],
                            "timestamp": [e["t"] for e in log],
                            "altitude_m": np.maximum(truth[:, 2] + rng.normal(0.0, altimeter_noise, len(log)), 0.0),
                            "score": np.where(seen, 0.95, np.nan), "xmin": box[:, 0], "ymin": box[:, 1],
                            "xmax": box[:, 2], "ymax": box[:, 3]})
        out.append((det, truth, [ACTION_NAMES[int(e["action"])] for e in log]))
    return out, cam.K


def figures(policy, recs, K, filter_opts) -> dict:
    """The replay of every recording with ``filter_opts`` (None: no filter), summed over the recordings."""
    from artuga.model.lander.replay import replay

    rows, acted, agree = 0, 0, 0
    errors: dict[str, list[float]] = {"observed": [], "predicted": []}
    for det, truth, actions in recs:
        a = replay(policy, det, K, None, filter_opts=filter_opts)
        state = a[["dx_m", "dy_m"]].to_numpy(np.float64)
        err = np.hypot(*(state - truth[:, :2]).T)
        for source in errors:
            errors[source] += err[(a["source"] == source).to_numpy()].tolist()
        rows += len(a)
        acted += int((a["source"] != "none").sum())
        agree += int(((a["action"].to_numpy() == np.array(actions)) & (a["source"] != "none").to_numpy()).sum())

    def stats(e: list[float]) -> dict:
        return {"rows": len(e), "mean_error_m": float(np.mean(e)) if e else None,
                "p95_error_m": float(np.percentile(e, 95)) if e else None}

    return {"rows": rows, "with_state": acted / rows, "action_agreement": agree / acted if acted else None,
            "observed": stats(errors["observed"]), "predicted": stats(errors["predicted"])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--flights", type=int, default=100, help="simulated flights (recordings)")
    ap.add_argument("--miss", type=float, action="append", default=None, help="share of rows without a detection "
                    "(repeatable; default 0.2 and 0.4)")
    ap.add_argument("--bridge", type=int, default=3, help="the filter's bound on predicted rows in a row")
    ap.add_argument("--pixel-noise", type=float, default=2.0, help="std of the pad's pixel (px)")
    ap.add_argument("--altimeter-noise", type=float, default=0.05, help="std of altitude_m (m)")
    ap.add_argument("--out", default="replay_filter", help="results name (benchmarks/results/NAME.json)")
    args = ap.parse_args()
    import torch
    from artuga.model.lander.tracker import FilterOptions

    torch.set_num_threads(1)
    t0 = time.time()
    policy = default_policy()
    result: dict = {"machine": machine_info(), "test_seed": TEST_SEED, "flights": args.flights, "start_z_m": [3, 8],
                    "bridge": args.bridge, "pixel_noise_px": args.pixel_noise,
                    "altimeter_noise_m": args.altimeter_noise, "policy": "land train defaults, seed 0", "rows": []}
    for miss in args.miss or [0.2, 0.4]:
        recs, K = recordings(policy, args.flights, miss, args.pixel_noise, args.altimeter_noise)
        entry = {"miss": miss, "filter": figures(policy, recs, K, FilterOptions(bridge=args.bridge)),
                 "no_filter": figures(policy, recs, K, None)}
        print(entry, flush=True)
        result["rows"].append(entry)
    result["seconds"] = round(time.time() - t0, 1)
    print("wrote", write_result(args.out, result))


if __name__ == "__main__":
    main()
