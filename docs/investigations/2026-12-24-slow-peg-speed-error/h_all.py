# part of docs/investigations/2026-12-24-slow-peg-speed-error.md; run from a working folder W holding
# W/exp (cellwet synth --small --seed 2019 --out W/exp) and W/ana (cellwet analyze W/exp/manifest.csv --out W/ana)

import os as _os
import pandas as pd
import numpy as np
import tifffile
from scipy.spatial import cKDTree
from skimage import measure
from cellwet.analysis import tracking
from cellwet.analysis.pipeline import TrackSettings

_W = _os.environ.get("W", ".")
S = TrackSettings()
dt = 7.5
px = 0.8
tr = pd.read_csv(_W + "/ana/tracks.csv")
truth = pd.read_csv(_W + "/exp/truth/tracks.csv")
truth["x_um"] = truth.x_image_um
rows = []
for f, gf in tr.groupby("file"):
    m = tifffile.imread(_W + "/exp/truth/masks/" + f.replace("_dic.", "_dic_labels."))
    tf = truth[truth.file == f]
    for fr, g in gf.groupby("frame"):
        t = tf[tf.frame == fr]
        d, i = cKDTree(t[["x_um", "y_um"]].to_numpy()).query(g[["x_um", "y_um"]].to_numpy())
        cells = t.cell.to_numpy()[i]
        props = {p.label: p for p in measure.regionprops(m[fr])}
        mx = [props[c + 1].centroid[1] * px if c + 1 in props else np.nan for c in cells]
        my = [props[c + 1].centroid[0] * px if c + 1 in props else np.nan for c in cells]
        ma = [props[c + 1].area if c + 1 in props else np.nan for c in cells]
        rows.append(
            g.assign(
                true_cell=cells,
                true_x_um=t.x_um.to_numpy()[i],
                true_y_um=t.y_um.to_numpy()[i],
                pd_um=d,
                mask_x_um=mx,
                mask_y_um=my,
                mask_area=ma,
            )
        )
P = pd.concat(rows, ignore_index=True)
P.to_csv(_W + "/paired.csv", index=False)
out = []
for (f, s), g in P.groupby(["file", "segment"]):
    kw = dict(lag_s=S.lag_s, frame_interval_s=dt)
    meas = tracking.velocities(g, **kw)["vx_um_per_s"].mean()
    true = tracking.velocities(g.assign(x_um=g.true_x_um, y_um=g.true_y_um), **kw)["vx_um_per_s"].mean()
    mask = tracking.velocities(g.assign(x_um=g.mask_x_um, y_um=g.mask_y_um), **kw)["vx_um_per_s"].mean()
    ar = g.area_px / g.mask_area
    out.append(
        dict(
            file=f,
            segment=s,
            h=g.chamber_height_um.iloc[0],
            coat=g.bottom_coating.iloc[0],
            n=len(g),
            true_cells=g.true_cell.nunique(),
            max_area_over_med=(g.area_px / g.area_px.median()).max(),
            min_area_over_med=(g.area_px / g.area_px.median()).min(),
            max_area_over_mask=ar.max(),
            med_area_over_mask=ar.median(),
            max_pd=g.pd_um.max(),
            meas=meas,
            true=true,
            mask=mask,
        )
    )
segs = pd.DataFrame(out).dropna(subset=["meas"])
segs.to_csv(_W + "/seg2.csv", index=False)
segs["bad"] = (segs.true_cells > 1) | (segs.max_area_over_mask > 1.3)
pd.set_option("display.width", 250)
res = []
for k, g in segs.groupby(["h", "coat"]):
    ok = g[~g.bad]
    ns = g[g.true_cells == 1]
    b, a = np.polyfit(ok.true, ok.meas, 1)
    res.append(
        dict(
            h=k[0],
            coat=k[1],
            n=len(g),
            n_swap=int((g.true_cells > 1).sum()),
            n_bad=int(g.bad.sum()),
            err_all=g.meas.mean() / g.true.mean() - 1,
            err_noswap=ns.meas.mean() / ns.true.mean() - 1,
            err_clean=ok.meas.mean() / ok.true.mean() - 1,
            slope_clean=b,
            icpt_clean_um_min=60 * a,
            mask_vs_true_clean=ok["mask"].mean() / ok.true.mean() - 1,
            meas_vs_mask_clean=ok.meas.mean() / ok["mask"].mean() - 1,
            mask_vs_true_all=g["mask"].mean() / g.true.mean() - 1,
            med_area_over_mask=g.med_area_over_mask.median(),
        )
    )
print(pd.DataFrame(res).round(4).to_string())
print(
    segs[segs.bad][
        [
            "file",
            "segment",
            "n",
            "true_cells",
            "max_area_over_med",
            "max_area_over_mask",
            "max_pd",
            "meas",
            "true",
        ]
    ]
    .assign(meas=lambda d: 60 * d.meas, true=lambda d: 60 * d.true)
    .round(3)
    .to_string()
)
