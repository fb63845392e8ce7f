# part of docs/investigations/2026-12-24-slow-peg-speed-error.md; run from a working folder W holding
# W/exp (cellwet synth --small --seed 2019 --out W/exp) and W/ana (cellwet analyze W/exp/manifest.csv --out W/ana)

import os as _os
import numpy as np
import pandas as pd
from pathlib import Path
from cellwet.synth.evaluate import evaluate_recovery, same_segment_truth, _truth_tracks, CONDITION
from cellwet.analysis.pipeline import TrackSettings

_W = _os.environ.get("W", ".")
exp, ana = Path(_W + "/exp"), Path(_W + "/ana")
r = evaluate_recovery(exp, ana)
pd.set_option("display.width", 250)
print(
    r["conditions"][
        CONDITION[:2]
        + [
            "n_segments",
            "mean_vx_um_per_s",
            "true_same_segments_vx_um_per_s",
            "segments_with_swapped_cells",
            "error_vs_same_segments",
            "error_vs_filtered",
        ]
    ].to_string()
)
s = TrackSettings()
truth = _truth_tracks(exp)
tracks = pd.read_csv(ana / "tracks.csv")
seg = same_segment_truth(tracks, truth, lag_s=s.lag_s, frame_interval_s=7.5)
seg.to_csv(_W + "/seg.csv", index=False)
print("lag_s", s.lag_s)
rows = []
print("nan segs", seg.vx_um_per_s.isna().sum(), seg.true_vx_um_per_s.isna().sum())
for k, g in seg.dropna(subset=["vx_um_per_s", "true_vx_um_per_s"]).groupby(CONDITION[:2]):
    ok = g[g.true_cells == 1]
    b, a = np.polyfit(g.true_vx_um_per_s, g.vx_um_per_s, 1)
    rows.append(
        dict(
            h=k[0],
            coat=k[1],
            n=len(g),
            n_swapped=int((g.true_cells > 1).sum()),
            err_all=g.vx_um_per_s.mean() / g.true_vx_um_per_s.mean() - 1,
            err_noswap=ok.vx_um_per_s.mean() / ok.true_vx_um_per_s.mean() - 1,
            median_ratio=(g.vx_um_per_s / g.true_vx_um_per_s).median() - 1,
            slope=b,
            intercept_um_per_min=a * 60,
            mean_diff_um_per_min=60 * (g.vx_um_per_s - g.true_vx_um_per_s).mean(),
            sem_diff=60 * (g.vx_um_per_s - g.true_vx_um_per_s).std() / np.sqrt(len(g)),
        )
    )
print(pd.DataFrame(rows).round(4).to_string())
