"""Agreement between two sets of tracks (trackpy columns ``frame, x, y, particle``, pixels).

Per frame, detections are paired one-to-one by the Hungarian algorithm on distance, pairs farther
than ``max_distance_px`` rejected. Reported: detection recall and precision against the reference,
and link agreement: of the reference's frame-to-frame links whose two ends are both paired, the
fraction that our tracks also link (same particle id in both frames).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment


def pair_detections(ours: pd.DataFrame, ref: pd.DataFrame, *, max_distance_px: float) -> pd.DataFrame:
    rows = []
    by_frame = dict(tuple(ours.groupby("frame")))
    for f, r in ref.groupby("frame"):
        o = by_frame.get(f)
        if o is None or o.empty:
            continue
        d = np.hypot(r["x"].to_numpy()[:, None] - o["x"].to_numpy()[None, :],
                     r["y"].to_numpy()[:, None] - o["y"].to_numpy()[None, :])
        ri, oi = linear_sum_assignment(d)
        ok = d[ri, oi] <= max_distance_px
        rp, op = r["particle"].to_numpy(), o["particle"].to_numpy()
        for a, b in zip(ri[ok], oi[ok]):
            rows.append((f, int(rp[a]), int(op[b]), float(d[a, b])))
    return pd.DataFrame(rows, columns=["frame", "ref_particle", "our_particle", "distance_px"])


def compare_tracks(ours: pd.DataFrame, ref: pd.DataFrame, *, max_distance_px: float) -> dict:
    frames = sorted(set(ref["frame"]) & set(ours["frame"]))
    ref = ref[ref["frame"].isin(frames)]
    ours = ours[ours["frame"].isin(frames)]
    pairs = pair_detections(ours, ref, max_distance_px=max_distance_px)
    key = pairs.set_index(["frame", "ref_particle"])["our_particle"].to_dict()
    n_links = agree = 0
    for pid, g in ref.sort_values("frame").groupby("particle"):
        fr = g["frame"].to_numpy()
        for f0, f1 in zip(fr[:-1], fr[1:]):
            if f1 != f0 + 1:
                continue
            a, b = key.get((f0, pid)), key.get((f1, pid))
            if a is None or b is None:
                continue
            n_links += 1
            agree += a == b
    return dict(frames=len(frames), reference_detections=len(ref), our_detections=len(ours),
                paired=len(pairs), recall=len(pairs) / max(len(ref), 1),
                precision=len(pairs) / max(len(ours), 1),
                median_distance_px=float(pairs["distance_px"].median()) if len(pairs) else np.nan,
                reference_links_compared=n_links, link_agreement=agree / n_links if n_links else np.nan)
