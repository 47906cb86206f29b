"""``artuga land --replay``: run a policy over recorded detections (docs/lander.md#replay).

Reads detections.csv (docs/formats.md#detections: ``frame,timestamp,altitude_m,score,xmin,
ymin,xmax,ymax`` in visual-camera pixels), turns each confident detection into a state
through the camera model and the altitude (:func:`artuga.model.lander.grid.pixel_to_state`),
and writes actions.csv: per frame the state, the snapped cell, the action, its five
Q-values and the next waypoint. A frame without a confident detection (score below
``conf``, no box, no altitude) gets the safe behaviour of the simulator (hold, then climb)
and says so in ``mode`` and ``reason``.

With the state filter (:mod:`artuga.model.lander.tracker`) every row is a decision of the
filter: a recording has no odometry, so the predict step dead-reckons the UAV's motion since
the previous row from what the recording and the replay have: horizontally the displacement
the previous decision commanded (its waypoint minus the state it acted on, nothing for hold
and climb), vertically the change of ``altitude_m`` between the two rows where both are known
(else the commanded one: the waypoint's, or one cell for a climb). ``source`` says per row
whether the state was the detection's (``observed``), the filter's prediction standing in
for a missed one (``predicted``), or none (the safe behaviour).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from artuga.core.errors import DataError
from artuga.datasets.box_rule import OK, box_faults, box_problem
from artuga.model.lander.flight import safe_behaviour
from artuga.model.lander.grid import ACTION_DELTAS, ACTION_NAMES, R_BODY_CAMERA_NADIR, box_centre, pixel_to_state
from artuga.model.lander.policy import Policy
from artuga.model.lander.tracker import FilterOptions, StateFilter
from artuga.model.lander_options import ReplayOptions

DETECTION_COLUMNS = ["frame", "timestamp", "altitude_m", "score", "xmin", "ymin", "xmax", "ymax"]
SOURCES = ("observed", "predicted", "none")  # the state of a row: the detection's, the filter's prediction, none
ACTION_COLUMNS = (["frame", "timestamp", "altitude_m", "score", "mode", "source", "reason", "dx_m", "dy_m", "dz_m",
                   "cell_x", "cell_y", "cell_z", "action"] + [f"q_{a}" for a in ACTION_NAMES]
                  + ["wp_x_m", "wp_y_m", "wp_z_m"])


def _numbers(df: pd.DataFrame, col: str, path: Path) -> np.ndarray:
    """A numeric column read as text: empty cells -> NaN (unknown); any other cell must be a finite number."""
    text = df[col].str.strip()
    empty = (text == "").to_numpy()
    values = pd.to_numeric(text.where(~empty), errors="coerce").to_numpy(np.float64)
    bad = ~empty & ~np.isfinite(values)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        try:
            float(text.iloc[i])
            what = "not a finite number"
        except ValueError:
            what = "not a number"
        raise DataError(f"row {i + 2}: {col} is {what} ({df[col].iloc[i]!r})", path)
    return values


def read_detections(path: str | Path, image_size: tuple[int, int]) -> pd.DataFrame:
    """Read and check detections.csv of a camera whose images are ``image_size`` (W, H); one-line
    DataError naming the file and row (header = row 1). An empty cell is unknown; a cell that is
    not a finite number (``nan``, ``inf``) is refused, and so is a box that breaks the box rule
    (docs/formats.md#boxes: inverted or past the image edge)."""
    path = Path(path)
    if not path.is_file():
        raise DataError("detections file not found", path)
    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot parse CSV ({(str(exc).splitlines() or [''])[0]})", path) from exc
    missing = [c for c in DETECTION_COLUMNS if c not in df.columns]
    if missing:
        raise DataError(f"missing columns {', '.join(missing)} (need {','.join(DETECTION_COLUMNS)})", path)
    if len(df) == 0:
        raise DataError("no detections (the file has a header only)", path)
    frames = df["frame"].str.strip()
    for col in DETECTION_COLUMNS[1:]:
        df[col] = _numbers(df, col, path)
    if (frames == "").any():
        raise DataError(f"row {int(np.flatnonzero((frames == '').to_numpy())[0]) + 2}: frame is empty", path)
    dup = frames.duplicated()
    if dup.any():
        i = int(np.flatnonzero(dup.to_numpy())[0])
        raise DataError(f"row {i + 2}: frame {frames.iloc[i]!r} is listed twice", path)
    ts = df["timestamp"].to_numpy()
    if not np.isfinite(ts).all():
        raise DataError(f"row {int(np.flatnonzero(~np.isfinite(ts))[0]) + 2}: timestamp is empty", path)
    back = np.flatnonzero(np.diff(ts) < 0)
    if len(back):
        i = int(back[0]) + 1
        raise DataError(f"row {i + 2}: timestamp {ts[i]:g} goes backwards (row {i + 1} has {ts[i - 1]:g})", path)
    alt = df["altitude_m"].to_numpy()
    neg = np.flatnonzero(alt < 0)
    if len(neg):
        raise DataError(f"row {int(neg[0]) + 2}: altitude_m {alt[neg[0]]:g} is negative", path)
    score = df["score"].to_numpy()
    out = np.flatnonzero((score < 0) | (score > 1))
    if len(out):
        raise DataError(f"row {int(out[0]) + 2}: score {score[out[0]]:g} is outside [0, 1]", path)
    box = df[["xmin", "ymin", "xmax", "ymax"]].to_numpy()
    full = np.isfinite(box).all(1)
    partial = np.isfinite(box).any(1) & ~full
    if partial.any():
        raise DataError(f"row {int(np.flatnonzero(partial)[0]) + 2}: box has empty cells (all four or none)", path)
    width, height = image_size
    bad = np.flatnonzero(full & (box_faults(box, width, height) != OK))
    if len(bad):
        raise DataError(f"row {int(bad[0]) + 2}: {box_problem(box[bad[0]], width, height)}", path)
    df["frame"] = frames
    return df[DETECTION_COLUMNS].reset_index(drop=True)


def miss_reason(altitude_m: float, score: float, has_box: bool, conf: float) -> str:
    """Why a row's detection gives no state (``reason`` of actions.csv)."""
    if not np.isfinite(altitude_m):
        return "no altitude"
    if not np.isfinite(score) or not has_box:
        return "no detection"
    if score < conf:
        return f"score {score:.3f} < {conf:g}"
    return "box does not meet the ground"


def replay(policy: Policy, detections: pd.DataFrame, K: np.ndarray, dist: np.ndarray | None,
           opts: ReplayOptions = ReplayOptions(), R_body_camera: np.ndarray = R_BODY_CAMERA_NADIR,
           filter_opts: FilterOptions | None = None) -> pd.DataFrame:
    """actions.csv rows (ACTION_COLUMNS) for every detection row, in order; with ``filter_opts`` the
    states go through the state filter, predicted as the module docstring says."""
    grid = policy.grid
    det = detections
    box = det[["xmin", "ymin", "xmax", "ymax"]].to_numpy(np.float64)
    alt = det["altitude_m"].to_numpy(np.float64)
    score = det["score"].to_numpy(np.float64)
    has_box = np.isfinite(box).all(1)
    states = np.full((len(det), 3), np.nan)
    ok = has_box & np.isfinite(alt) & (score >= opts.conf)
    if ok.any():
        states[ok] = pixel_to_state(box_centre(box[ok]), alt[ok], K, dist, R_body_camera)
    ok &= np.isfinite(states).all(1)
    filt = StateFilter(filter_opts) if filter_opts is not None else None
    odo = np.array([0.0, 0.0, alt[0] if len(alt) and np.isfinite(alt[0]) else 0.0])  # dead reckoning (m)
    command = np.zeros(3)  # the displacement the previous decision commanded (m)
    rows = []
    misses = 0
    for i in range(len(det)):
        row: dict[str, object] = {c: det[c].iloc[i] for c in ("frame", "timestamp", "altitude_m", "score")}
        est: np.ndarray | None = states[i] if ok[i] else None
        bridged = False
        if filt is not None:
            if i > 0:
                moved = command.copy()
                if np.isfinite(alt[i]) and np.isfinite(alt[i - 1]):
                    moved[2] = alt[i] - alt[i - 1]
                odo = odo + moved
            est, bridged = filt.step(est, odo)
        source = "observed" if ok[i] else "predicted" if bridged else "none"
        reason = "" if ok[i] else miss_reason(alt[i], score[i], bool(has_box[i]), opts.conf)
        if est is not None:
            misses = 0
            action, q, cell = policy.act(est)
            wp = grid.metres(cell + ACTION_DELTAS[action])
            command = wp - est
            row.update(mode="policy", source=source, reason=reason, dx_m=est[0], dy_m=est[1], dz_m=est[2],
                       cell_x=int(cell[0]), cell_y=int(cell[1]), cell_z=int(cell[2]), action=ACTION_NAMES[action],
                       wp_x_m=wp[0], wp_y_m=wp[1], wp_z_m=wp[2])
            row.update({f"q_{a}": float(v) for a, v in zip(ACTION_NAMES, q, strict=True)})
        else:
            misses += 1
            z = float(alt[i])
            mode = safe_behaviour(misses, z if np.isfinite(z) else 0.0, grid.resolution, grid.z_limit,
                                  opts.hold_decisions)
            wp_z = min(z + grid.resolution, grid.z_limit) if mode == "climb" else z
            climb = (wp_z - z if np.isfinite(z) else grid.resolution) if mode == "climb" else 0.0
            command = np.array([0.0, 0.0, climb])
            row.update(mode=mode, source=source, reason=reason, action=mode, wp_z_m=wp_z)
        rows.append(row)
    return pd.DataFrame(rows, columns=ACTION_COLUMNS)


def replay_summary(actions: pd.DataFrame) -> dict[str, object]:
    """The ``--json`` figures of actions.csv rows: frames per ``mode`` and per ``source``, and the
    bridged (predicted) decisions' count and share of all rows."""
    modes = actions["mode"].value_counts().to_dict()
    sources = {s: int((actions["source"] == s).sum()) for s in SOURCES}
    n = len(actions)
    return {"modes": {str(k): int(v) for k, v in modes.items()}, "sources": sources,
            "bridged": sources["predicted"], "bridged_share": sources["predicted"] / n if n else 0.0}


def write_actions(path: str | Path, actions: pd.DataFrame) -> None:
    from artuga.core.io import atomic_path

    with atomic_path(path) as tmp:
        actions.to_csv(tmp, index=False, float_format="%.6f")
