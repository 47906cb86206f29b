"""One Markdown section per benchmark result, for benchmarks/tables.py.

Each ``Section`` names the result file (``benchmarks/results/<name>.json``), the script that writes
it, what it measures, a one-line headline figure and the tables. Every figure is read from the
result; nothing here is a measurement.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from table_closed_loop import closed_loop_body, closed_loop_head  # noqa: E402
from table_format import Result, Section, num, pct, provenance, table, yes  # noqa: E402
from table_replay_filter import replay_filter_body, replay_filter_head  # noqa: E402
from table_robustness import (  # noqa: E402
    ablations_body,
    ablations_head,
    lander_body,
    lander_head,
    robustness_body,
    robustness_head,
)
from table_scale import scale_body, scale_head  # noqa: E402
from table_startup import startup_body, startup_head  # noqa: E402

# --- the capture and calibration tools -------------------------------------------------------------


def _synth(r: Result) -> str:
    rows = [[x["workers"], x["frames"], num(x["seconds"], 1), num(x["frames_per_s"]), num(x["capture_mb"], 1),
             yes(x.get("meets_target"))] for x in r["runs"]]
    return table(["workers", "frames", "seconds", "frames/s", "capture (MB)",
                  f"<= {r['target_s_per_914_frames']:.0f} s"], rows)


def _synth_head(r: Result) -> str:
    best = min(r["runs"], key=lambda x: x["seconds"])
    return f"{best['seconds']:.0f} s for {best['frames']} frames with {best['workers']} workers"


def _ingest(r: Result) -> str:
    rows = [[x["storage"], x["frames"], num(x["bag_mb"], 1), num(x["fps"], 1), num(x["wall_s"]), num(x["cpu_s"]),
             num(x["peak_rss_mb"], 1)] for x in r["runs"]]
    out = table(["storage", "frames", "bag (MB)", "frames/s", "wall (s)", "CPU (s)", "peak RSS (MB)"], rows)
    steady = ", ".join(f"{k} {v:.1f}" for k, v in r["steady_fps"].items())
    ratio = ", ".join(f"{k} {v:.3f}" for k, v in r["peak_rss_ratio_4n_over_n"].items())
    cpu = ", ".join(f"{k} {v:.2f}" for k, v in r["cpu_ms_per_frame"].items())
    # rows measured at another time than the file's (bench_ingest.py --storages replaces only those)
    own = {x["storage"]: provenance(x) for x in r["runs"] if isinstance(x.get("machine"), dict)}
    other = "".join(f"The {k} rows: measured on {v}.\n" for k, v in own.items() if v != provenance(r))
    return out + (f"\nSteady frames/s (between the N and 4N runs): {steady}; CPU ms per frame: {cpu}; "
                  f"peak RSS 4N / N: {ratio}. Target: {r['target_fps']:.0f} frames/s.\n") + other


def _ingest_head(r: Result) -> str:
    longest = max(x["frames"] for x in r["runs"])
    fps = ", ".join(f"{x['fps']:.0f} ({x['storage']})" for x in r["runs"] if x["frames"] == longest)
    return f"{fps} frames/s on {longest}-frame bags; peak RSS {max(x['peak_rss_mb'] for x in r['runs']):.0f} MB"


def _fuse(r: Result) -> str:
    rows = [[w, num(x["wall_s"], 1), num(x["fps"], 1), num(x["fps_including_startup"], 1), num(x["speedup"])]
            for w, x in r["runs"].items()]
    return (f"{r['frames']} frames fused at {r['size']} px.\n\n"
            + table(["workers", "wall (s)", "frames/s", "frames/s incl. start-up", "speedup"], rows))


def _fuse_head(r: Result) -> str:
    return ", ".join(f"{x['fps']:.1f} frames/s with {w} worker{'s' if w != '1' else ''}" for w, x in r["runs"].items())


THERMAL_KEYS = (("background_mean", "background median, mean"), ("background_std", "background median, std"),
                ("marker_peak_above_background_mean", "heater peak above it, mean"),
                ("marker_peak_above_background_p10", "heater peak above it, p10"),
                ("saturated_frames", "frames whose box saturates"),
                ("decoy_as_hot_frames", "frames with a decoy as hot as the box"))
THERMAL_MODES = ("fixed", "ambient", "percentile")


def _thermal(r: Result) -> str:
    rows = [[label] + [pct(r[m][k]) if k.endswith("frames") else num(r[m][k], 1) for m in THERMAL_MODES]
            for k, label in THERMAL_KEYS]
    return (f"Fused 160 px thermal channel (grey levels), {r['frames']} frames (seed {r['seed']}); "
            f"figure: `{r['figure']}`.\n\n" + table(["", *(f"`--thermal {m}`" for m in THERMAL_MODES)], rows))


def _thermal_head(r: Result) -> str:
    return (f"background std {r['ambient']['background_std']:.1f} grey levels with `ambient`, "
            f"{r['fixed']['background_std']:.1f} with `fixed`")


def _projection(r: Result) -> str:
    rows = []
    for k, label in (("k5", "5"), ("k14", "14")):
        for key, what in (("artuga_total_ms", "artuga: projection, z-buffer and render"),
                          ("artuga_projection_ms", "artuga: projection only"),
                          ("cv2_projectPoints_ms", "cv2.projectPoints (projection only)")):
            t = r[k][key]
            rows.append([f"{what}, {label} coefficients", num(t["median_ms"]), num(t["p10_ms"]), num(t["p90_ms"])])
    for key, what in (("zbuffer_render_ms", "z-buffer and render alone"), ("densify2_ms", "render with densify 2")):
        t = r[key]
        rows.append([what, num(t["median_ms"]), num(t["p10_ms"]), num(t["p90_ms"])])
    w, h = r["image"]
    return (f"{r['points']:,} points into {w}x{h}, {r['threads']} thread, {r['runs']} runs; "
            f"{r['in_image']:,} land in the image.\n\n" + table(["", "median (ms)", "p10 (ms)", "p90 (ms)"], rows))


def _projection_head(r: Result) -> str:
    return (f"{r['k5']['artuga_total_ms']['median_ms']:.1f} ms with z-buffer and render; cv2.projectPoints "
            f"{r['k5']['cv2_projectPoints_ms']['median_ms']:.0f} ms (projection only)")


def _pose_err(e: dict[str, float]) -> str:
    return f"{e['rotation_deg']:.4f} deg / {100 * e['translation_m']:.2f} cm"


def _extrinsics(r: Result) -> str:
    rows = [[x["seed"], x["views"], num(x["seconds"]), num(x["visual_rms_px"], 3), num(x["thermal_rms_px"], 3),
             _pose_err(x["T_visual_lidar"]), _pose_err(x["T_visual_thermal"]), yes(x["meets_target"])]
            for x in r["runs"]]
    rows.append(["worst", "", "", "", "", _pose_err(r["worst"]["T_visual_lidar"]),
                 _pose_err(r["worst"]["T_visual_thermal"]), yes(r["meets_target"])])
    sub = [[x["views"], num(x["seconds"]), _pose_err(x["T_visual_lidar"]), _pose_err(x["T_visual_thermal"])]
           for x in r["subsets"]]
    t = r["target"]
    return (table(["seed", "views", "seconds", "visual RMS (px)", "thermal RMS (px)", "camera<-LiDAR error",
                   "visual<-thermal error", f"within {t['rotation_deg']} deg / {100 * t['translation_m']:.0f} cm"],
                  rows)
            + f"\nFewer views (seed {r['subsets_seed']}):\n\n"
            + table(["views", "seconds", "camera<-LiDAR error", "visual<-thermal error"], sub))


def _extrinsics_head(r: Result) -> str:
    return (f"worst error LiDAR {_pose_err(r['worst']['T_visual_lidar'])}, thermal "
            f"{_pose_err(r['worst']['T_visual_thermal'])}")


def _annotate(r: Result) -> str:
    rows = [[x["seed"], x["frames"], pct(x["positives_iou80"]), pct(x["positives_iou90"]), pct(x["negatives_empty"]),
             pct(x["positives_auto_accepted"]), pct(x["needs_review"]), len(x["wrong_not_flagged"]),
             num(x["seconds_per_frame"], 3), num(x["review_seconds_per_100_frames"], 3)] for x in r["runs"]]
    t = r["targets"]
    return (table(["seed", "frames", "positives IoU >= 0.8", "IoU >= 0.9", "negatives empty", "auto-accepted",
                   "needs review", "wrong, not flagged", "s / frame", "review s / 100 frames"], rows)
            + f"\nTargets: {pct(t['positives_iou80'], 0)} at IoU >= 0.8, {pct(t['positives_iou90'], 0)} at "
              f"IoU >= 0.9, {pct(t['negatives_empty'], 0)} of negatives empty; met: {yes(r['meets_targets'])}.\n")


def _annotate_head(r: Result) -> str:
    return (f"{pct(r['worst']['positives_iou90'], 0)} of positives at IoU >= 0.9, "
            f"{pct(r['worst']['negatives_empty'], 0)} of negatives empty (worst seed), "
            f"{r['wrong_not_flagged']} wrong unflagged")


# --- augment, the model, evaluation ----------------------------------------------------------------


def _augment(r: Result) -> str:
    lib = [[op, num(x["artuga_ips"], 0), num(x["albumentations_ips"], 0), f"{x['speedup']:.1f}x"]
           for op, x in r["library"].items()]
    c = r["command"]
    cmd = [["`artuga augment --workers 1`", num(c["artuga_w1_seconds"]), num(c["artuga_w1_ips"], 0)],
           ["`artuga augment --workers 2`", num(c["artuga_w2_seconds"]), num(c["artuga_w2_ips"], 0)],
           [f"albumentations {r['albumentations']} script", num(c["albumentations_seconds"]),
            num(c["albumentations_ips"], 0)]]
    return (f"Ops: {r['ops']}. Library path, images/s:\n\n"
            + table(["op", "artuga", f"albumentations {r['albumentations']}", "speedup"], lib)
            + f"\nWhole command: {c['images_in']} images in ({c['train_images']} train), {c['copies_written']} "
              f"copies written, PNG read and write and process start included:\n\n"
            + table(["", "seconds", "copies/s"], cmd))


def _augment_head(r: Result) -> str:
    a, c = r["library"]["all"], r["command"]
    return (f"{a['artuga_ips']:.0f} img/s vs albumentations {a['albumentations_ips']:.0f} ({a['speedup']:.0f}x); "
            f"whole command {c['speedup_w1']:.1f}x")


def _model(r: Result) -> str:
    rows = []
    for preset in ("paper", "tiny"):
        for name, x in r[preset].items():
            if isinstance(x, dict) and "parameters" in x:
                rows.append([f"{'ViTAL' if name == 'vital' else 'ViT-B/16'} (`{preset}`)", f"{x['parameters']:,}",
                             num(x["gflops"]), "x".join(map(str, x["input"])), num(x["latency_ms"], 1),
                             num(x["onnx_latency_ms"], 1), num(x["throughput_ips"], 1),
                             num(x["onnx_throughput_ips"], 1), pct(x["fraction_of_peak"])])
    return ("Batch-1 latency (median after warm-up) and batch-16 throughput, random weights.\n\n"
            + table(["model", "parameters", "GFLOPs", "input", "eager (ms)", "ONNX Runtime (ms)", "eager img/s",
                     "ONNX img/s", "of matmul peak"], rows))


def _model_head(r: Result) -> str:
    v, b = r["paper"]["vital"], r["paper"]["vit_b16"]
    return (f"ViTAL {v['parameters'] / 1e6:.2f} M parameters vs ViT-B/16 {b['parameters'] / 1e6:.1f} M; eager "
            f"{v['latency_ms']:.0f} vs {b['latency_ms']:.0f} ms, ONNX Runtime {v['onnx_latency_ms']:.0f} vs "
            f"{b['onnx_latency_ms']:.0f} ms")


def _recipe(r: Result) -> str:
    h, t = r["heldout"], r["targets"]
    rows = [[r["preset"], num(r["frames"]), num(r["train_images"]), f"{r['best_epoch']} of {r['epochs']}",
             num(r["train_seconds"], 1), num(r["peak_rss_mb"], 0), num(h["tpr"]), num(h["tnr"]), num(h["f1"]),
             num(h["ap50"], 3), num(h["ap50_95"], 3)]]
    return (table(["preset", "frames", "training images", "best epoch", "training (s)", "peak RSS (MB)",
                   "TPR", "TNR", "F1", "AP50", "AP50:95"], rows)
            + f"\nHeld-out capture of {r['heldout_frames']} frames. Targets: TPR >= {t['tpr']}, AP50 >= {t['ap50']}, "
              f"training <= {t['train_seconds']} s, <= {t['peak_rss_mb']} MB; met: {yes(r['meets_targets'])}.\n")


def _recipe_head(r: Result) -> str:
    return (f"held-out TPR {r['heldout']['tpr']:.2f}, AP50 {r['heldout']['ap50']:.2f}; training "
            f"{r['train_seconds']:.0f} s, {r['peak_rss_mb']:.0f} MB")


LOSS_NAMES = {"giou": "GIoU", "diou": "DIoU", "ciou": "CIoU"}


def _losses(r: Result) -> str:
    paper = r["paper_table_I"]
    rows = [[LOSS_NAMES.get(x["loss"], x["loss"]), num(x["heldout_ap50"], 3), num(x["heldout_ap50_95"], 3),
             num(x["heldout_tpr"]), num(x["heldout_f1"], 3), x["best_epoch"], num(x["train_seconds"], 1),
             f"{paper[x['loss']][0]} / {paper[x['loss']][1]}" if x["loss"] in paper else ""] for x in r["rows"]]
    return table(["box loss", "held-out AP50", "AP50:95", "TPR", "F1", "best epoch", "training (s)",
                  "paper AP50 / AP50:95"], rows)


def _losses_head(r: Result) -> str:
    return "held-out AP50 " + ", ".join(f"{LOSS_NAMES.get(x['loss'], x['loss'])} {x['heldout_ap50']:.3f}"
                                        for x in r["rows"])


def _eval(r: Result) -> str:
    c = r["coco_mode"]
    rows = [["`--labels` / `--predictions`", num(r["artuga_s"], 3), num(r["pycocotools_s"], 3),
             f"{r['speedup']:.1f}x", f"{r['cpu_speedup']:.1f}x", r["max_abs_ap_difference"]],
            ["`--coco-gt` / `--coco-dt`", num(c["artuga_s"], 3), num(c["pycocotools_s"], 3),
             f"{c['speedup']:.1f}x", "", c["max_abs_stat_difference"]]]
    return (f"{r['images']:,} images, {r['predictions']:,} predictions, median of {r['repeats']} whole-process "
            f"runs; AP50 {r['ap50']:.4f}, AP50:95 {r['ap50_95']:.4f} (pycocotools: {r['pycocotools_ap50']:.4f}, "
            f"{r['pycocotools_ap50_95']:.4f}).\n\n"
            + table(["mode", "artuga (s)", "pycocotools (s)", "speedup", "CPU-time speedup", "max AP difference"],
                    rows))


def _eval_head(r: Result) -> str:
    return (f"{r['artuga_s']:.2f} s vs pycocotools {r['pycocotools_s']:.2f} s ({r['speedup']:.1f}x), "
            f"AP difference {r['max_abs_ap_difference']}")



# --- the project itself ------------------------------------------------------------------------------

SUITE_PHASES = (("setup-runtime", "runtime set-up (scripts/setup.sh)"),
                ("quick-start-pipeline", "the Quick start pipeline, miniature"),
                ("setup-dev", "dev set-up (scripts/setup.sh --dev)"), ("ruff", "ruff check"),
                ("docs", "mkdocs build --strict"), ("unit", "unit tier (pytest)"),
                ("slow", "slow tier (pytest -m slow)"))


def _tier(counted: dict | None) -> str:
    if not counted:
        return ""
    return ", ".join(f"{counted[k]} {k}" for k in ("passed", "failed", "skipped", "error") if counted.get(k))


def _suite(r: Result) -> str:
    got = r["phases_s"]
    rows = [[what, num(got.get(name)), _tier(r["unit"]) if name == "unit" else
             _tier(r["slow"]) if name == "slow" else ""] for name, what in SUITE_PHASES if name in got]
    rows.append(["**`.ci/run` in a fresh clone**", f"**{num(r['ci_s'], 0)}**", f"exit {r['exit_code']}"])
    targets = r["targets_s"]
    return table(["phase", "seconds", "tests"], rows) + (
        f"\nTargets: the unit tier under {targets['unit_s']} s, the whole run under {targets['ci_s']} s "
        f"(met: {yes(r['meets_targets'])}).\n")


def _suite_head(r: Result) -> str:
    return (f"unit tier {r['phases_s'].get('unit', '?')} s, whole `.ci/run` {r['ci_s']:.0f} s "
            f"({_tier(r['unit'])} + {_tier(r['slow'])})")


def _view(r: Result) -> str:
    rows = [[r["frames"], "x".join(map(str, r["visual_size"])), r["messages"], num(r["seconds"], 1), num(r["cpu_s"], 1),
             num(r["frames_per_s"], 1), num(r["mcap_mb"], 1), num(r["capture_mb"], 1), yes(r["same_bytes"])]]
    return table(["frames", "visual", "messages", "seconds", "CPU (s)", "frames/s", "MCAP (MB)", "capture (MB)",
                  "same bytes twice"], rows)


def _view_head(r: Result) -> str:
    return (f"{r['frames']} frames in {r['seconds']:.1f} s, {r['mcap_mb']:.0f} MB "
            f"(the capture: {r['capture_mb']:.0f} MB)")


SECTIONS = (
    Section("suite", "Test suite and CI", "bench_suite.py",
            "`.ci/run` in a fresh clone: both set-ups, the Quick start pipeline, lint, docs, both test tiers",
            _suite_head, _suite),
    Section("synth", "Simulator", "bench_synth.py", "`artuga synth`: time to simulate the paper's 914 frames",
            _synth_head, _synth),
    Section("ingest", "Bag ingest", "bench_ingest.py",
            "`artuga ingest`: frames/s and peak memory on ROS 1 (plain, bz2 chunks) and mcap bags of N and 4N frames",
            _ingest_head,
            _ingest),
    Section("fuse", "Fusion", "bench_fuse.py", "`artuga fuse`: frames/s of a 914-frame capture, 1 and 2 workers",
            _fuse_head, _fuse),
    Section("scale", "Beyond one machine", "bench_scale.py",
            "`--executor ray` against local workers (fuse, augment), and a fleet ingest against one command a bag",
            scale_head, scale_body),
    Section("thermal", "Thermal channel modes", "bench_thermal.py",
            "what each `fuse --thermal` mode leaves of the marker's heat signature", _thermal_head, _thermal),
    Section("projection", "Projection", "bench_projection.py",
            "`artuga project`: 100k LiDAR points into a camera on one core, against cv2.projectPoints",
            _projection_head, _projection),
    Section("extrinsics", "Extrinsic calibration", "bench_extrinsics.py",
            "`artuga calibrate extrinsics`: error against the simulated truth over 40 views", _extrinsics_head,
            _extrinsics),
    Section("annotate", "Auto-annotation", "bench_annotate.py",
            "`artuga annotate auto` against the simulator's truth, and the review page", _annotate_head, _annotate),
    Section("augment", "Augmentation", "bench_augment.py",
            "`artuga augment` against albumentations, in process and as a whole command", _augment_head, _augment),
    Section("model", "Model size and latency", "bench_model.py",
            "`artuga bench`: ViTAL against ViT-B/16, PyTorch eager and ONNX Runtime", _model_head, _model),
    Section("train_recipe", "Training recipe", "bench_train_recipe.py",
            "the 914-frame synthetic recipe with the tiny preset: held-out metrics, time, memory", _recipe_head,
            _recipe),
    Section("model_losses", "Box losses (paper Table I)", "bench_losses.py",
            "GIoU, DIoU and CIoU on the synthetic recipe, one seed each", _losses_head, _losses),
    Section("eval", "Evaluation", "bench_eval.py", "`artuga eval` against pycocotools' COCOeval, whole processes",
            _eval_head, _eval),
    Section("robustness", "Modality failure, weather, ViTAL vs ViT (paper Tables II-IV)", "bench_robustness.py",
            "the default recipe trained over several seeds and evaluated on a held-out capture", robustness_head,
            robustness_body),
    Section("lander", "Lander", "bench_lander.py",
            "`artuga land`: success and deviation, against Stable-Baselines3, perception in the loop",
            lander_head, lander_body),
    Section("lander_ablations", "Lander: the open choices", "bench_lander.py --ablation-cases",
            "each open choice of Algorithm 1 and the DQN against the defaults", ablations_head, ablations_body),
    Section("closed_loop", "Lander: the closed loop under sensor failure and weather", "bench_closed_loop.py",
            "`land sim --detector --condition`: each Table II and III row and Night, with and without the state "
            "filter", closed_loop_head, closed_loop_body),
    *(Section(f"closed_loop_s{seed}", f"Lander: the closed loop with the detector of training seed {seed}",
              f"bench_closed_loop.py --detector run_vital_s{seed}/best.pt --flights 30 --out closed_loop_s{seed}",
              "the closed-loop table for another of the default recipe's three detectors",
              closed_loop_head, closed_loop_body) for seed in (1, 2)),
    Section("closed_loop_hard_rows", "Lander: the two hardest closed-loop rows at 100 flights",
            "bench_closed_loop.py --conditions 'Thermal,Fog [90%,100%]' --flights 100",
            "the two lowest rows of the closed-loop table, flown again with more flights", closed_loop_head,
            closed_loop_body),
    Section("replay_filter", "Lander: the state filter in the replay", "bench_replay_filter.py",
            "`land --replay` of simulated flights' detections with missed frames, with and without the state filter",
            replay_filter_head, replay_filter_body),
    Section("view", "Foxglove view", "bench_view.py",
            "`artuga view --capture`: a simulated capture as an MCAP file, written twice", _view_head, _view),
    Section("cli_startup", "Command-line start-up", "bench_cli_startup.py",
            "`artuga --help` and `artuga --version` in a fresh process, against `python -c pass`", startup_head,
            startup_body),
)
