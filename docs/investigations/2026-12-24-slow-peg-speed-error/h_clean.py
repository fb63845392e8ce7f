# part of docs/investigations/2026-12-24-slow-peg-speed-error.md; run from a working folder W holding
# W/exp (cellwet synth --small --seed 2019 --out W/exp) and W/ana (cellwet analyze W/exp/manifest.csv --out W/ana)

import os as _os
import pandas as pd
import numpy as np

_W = _os.environ.get("W", ".")
segs = pd.read_csv(_W + "/seg2.csv")
P = pd.read_csv(_W + "/paired.csv")
segs["bad"] = (segs.true_cells > 1) | (segs.max_pd > 2.5)
# hyp 3: drift of detected area relative to the true mask along the track (per frame, fraction), clean segments
P = P.merge(segs[["file", "segment", "bad"]], on=["file", "segment"])


def slope(g):
    r = g.area_px / g.mask_area
    return np.polyfit(g.frame, r / r.mean(), 1)[0] if len(g) > 2 else np.nan


dr = (
    P[~P.bad]
    .groupby(["file", "segment"])
    .apply(slope, include_groups=False)
    .rename("area_drift_per_frame")
    .reset_index()
)
segs = segs.merge(dr, on=["file", "segment"], how="left")
res = []
for k, g in segs.groupby(["h", "coat"]):
    ok = g[~g.bad]
    b, a = np.polyfit(ok.true, ok.meas, 1)
    d = 60 * (ok.meas - ok.true)
    res.append(
        dict(
            h=k[0],
            coat=k[1],
            n=len(g),
            n_bad=int(g.bad.sum()),
            err_all=g.meas.mean() / g.true.mean() - 1,
            err_clean=ok.meas.mean() / ok.true.mean() - 1,
            sem_clean=d.std() / np.sqrt(len(ok)) / (60 * ok.true.mean()),
            median_ratio_clean=(ok.meas / ok.true).median() - 1,
            slope_clean=b,
            icpt_um_min=60 * a,
            mask_vs_true_all=g["mask"].mean() / g.true.mean() - 1,
            meas_vs_mask_clean=ok.meas.mean() / ok["mask"].mean() - 1,
            area_drift_pct_per_frame=100 * ok.area_drift_per_frame.mean(),
        )
    )
pd.set_option("display.width", 250)
print(pd.DataFrame(res).round(4).to_string())
g = segs[(segs.h == 7) & (segs.coat == "PEG") & ~segs.bad].assign(d=lambda d: 60 * (d.meas - d.true))
print(
    g.reindex(g.d.abs().sort_values(ascending=False).index)[
        ["file", "segment", "n", "max_pd", "max_area_over_med", "meas", "true", "d"]
    ]
    .head(5)
    .assign(meas=lambda d: 60 * d.meas, true=lambda d: 60 * d.true)
    .round(3)
    .to_string()
)
