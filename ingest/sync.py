"""Header-stamp synchronisation: which visual, thermal and LiDAR messages make one frame.

The rule (docs/ingest.md#synchronisation): a frame is a visual message for which a thermal
and a LiDAR message lie within ``max_skew`` of its stamp. Candidate sets (visual, thermal,
LiDAR) with both differences inside the window are taken tightest first: in order of
increasing max(|thermal - visual|, |lidar - visual|), ties broken by the sum, then by the
visual, thermal and LiDAR stamps; a set is kept when none of its three messages is used
yet. So every message is used at most once, a message goes to the nearest stamps unless a
tighter set claimed one of them, no message is spent on a visual message that cannot be
completed, and the order of the messages in the bag plays no part.

A visual message left out has a reason: ``no_thermal`` / ``no_lidar`` (none within the
window) or ``thermal_taken`` / ``lidar_taken`` (every one within the window went to a
tighter set), joined by ``+``.

Pure numpy on int64 nanosecond stamps; the arrays are a few numbers per message.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from artuga.core.errors import UsageError

MAX_CANDIDATES = 20_000_000  # candidate sets: beyond this the window is far wider than the sensor periods


@dataclass(frozen=True)
class SyncResult:
    """frames: (F, 3) int64 indices (visual, thermal, lidar) into the input arrays, in visual-stamp order.

    left_out: (L,) visual indices not made into frames, in stamp order; reasons: L strings;
    nearest_ms: (L, 2) float, signed difference (other - visual, ms) to the nearest thermal and
    LiDAR stamp within the window (NaN: none).
    """

    frames: np.ndarray
    left_out: np.ndarray
    reasons: list[str]
    nearest_ms: np.ndarray


def candidate_pairs(visual: np.ndarray, other: np.ndarray, max_skew_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """Every (i, j) with |other[j] - visual[i]| <= max_skew_ns. visual: (V,), other: (O,) int64 -> two (P,)."""
    order = np.argsort(other, kind="stable")
    s = other[order]
    lo = np.searchsorted(s, visual - max_skew_ns, side="left")
    hi = np.searchsorted(s, visual + max_skew_ns, side="right")
    counts = hi - lo
    i = np.repeat(np.arange(visual.size, dtype=np.int64), counts)
    first = np.repeat(lo - (np.cumsum(counts) - counts), counts)
    j = order[first + np.arange(i.size)] if i.size else np.zeros(0, np.int64)
    return i, j.astype(np.int64)


def nearest_ms(visual: np.ndarray, other: np.ndarray, max_skew_ns: int) -> np.ndarray:
    """(V,) signed difference (ms) from each visual stamp to the nearest ``other`` stamp, NaN beyond the window."""
    out = np.full(visual.size, np.nan)
    if other.size == 0 or visual.size == 0:
        return out
    s = np.sort(other)
    pos = np.searchsorted(s, visual)
    before = s[np.clip(pos - 1, 0, s.size - 1)] - visual
    after = s[np.clip(pos, 0, s.size - 1)] - visual
    d = np.where(np.abs(before) <= np.abs(after), before, after)
    return np.where(np.abs(d) <= max_skew_ns, d / 1e6, out)


def synchronise(visual: np.ndarray, thermal: np.ndarray, lidar: np.ndarray, max_skew_ns: int) -> SyncResult:
    """Form frames from stamps (int64 ns, any order). visual: (V,), thermal: (T,), lidar: (L,). See the module doc."""
    visual, thermal, lidar = (np.asarray(a, np.int64).reshape(-1) for a in (visual, thermal, lidar))
    vt, t = candidate_pairs(visual, thermal, max_skew_ns)
    vl, l_ = candidate_pairs(visual, lidar, max_skew_ns)
    # join the two pair lists on the visual index: every (v, t, l) with both inside the window
    nt = np.bincount(vt, minlength=visual.size)
    nl = np.bincount(vl, minlength=visual.size)
    n_sets = int(np.sum(nt * nl))
    if n_sets > MAX_CANDIDATES:
        raise UsageError(f"--max-skew-ms {max_skew_ns / 1e6:g} is far wider than the sensors' periods "
                         f"({n_sets} candidate sets); use a window shorter than the slowest sensor's period")
    t_start = np.cumsum(nt) - nt
    l_start = np.cumsum(nl) - nl
    v = np.repeat(np.arange(visual.size, dtype=np.int64), nt * nl)
    within = np.arange(v.size) - np.repeat(np.cumsum(nt * nl) - nt * nl, nt * nl)
    nl_v = np.maximum(nl[v], 1)
    ti = t[t_start[v] + within // nl_v] if v.size else np.zeros(0, np.int64)
    li = l_[l_start[v] + within % nl_v] if v.size else np.zeros(0, np.int64)
    dt = np.abs(thermal[ti] - visual[v])
    dl = np.abs(lidar[li] - visual[v])
    order = np.lexsort((lidar[li], thermal[ti], visual[v], dt + dl, np.maximum(dt, dl)))
    used_v = np.zeros(visual.size, bool)
    used_t = np.zeros(thermal.size, bool)
    used_l = np.zeros(lidar.size, bool)
    chosen_t = np.full(visual.size, -1, np.int64)
    chosen_l = np.full(visual.size, -1, np.int64)
    for k in order.tolist():
        a, b, c = v[k], ti[k], li[k]
        if not (used_v[a] or used_t[b] or used_l[c]):
            used_v[a] = used_t[b] = used_l[c] = True
            chosen_t[a], chosen_l[a] = b, c
    by_stamp = np.argsort(visual, kind="stable")
    kept = by_stamp[used_v[by_stamp]]
    frames = np.stack([kept, chosen_t[kept], chosen_l[kept]], axis=1)
    left = by_stamp[~used_v[by_stamp]]
    near = np.stack([nearest_ms(visual[left], thermal, max_skew_ns),
                     nearest_ms(visual[left], lidar, max_skew_ns)], axis=1).reshape(-1, 2)
    # a modality is 'taken' for a visual message when all its candidates within the window are used
    free_t = np.bincount(vt, weights=~used_t[t], minlength=visual.size)
    free_l = np.bincount(vl, weights=~used_l[l_], minlength=visual.size)
    reasons = []
    for vi in left.tolist():
        parts = []
        for name, n, free in (("thermal", nt[vi], free_t[vi]), ("lidar", nl[vi], free_l[vi])):
            if n == 0:
                parts.append(f"no_{name}")
            elif free == 0:
                parts.append(f"{name}_taken")
        reasons.append("+".join(parts))
    return SyncResult(frames, left, reasons, near)
