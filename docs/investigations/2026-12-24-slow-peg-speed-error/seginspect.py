# part of docs/investigations/2026-12-24-slow-peg-speed-error.md; run from a working folder W holding
# W/exp (cellwet synth --small --seed 2019 --out W/exp) and W/ana (cellwet analyze W/exp/manifest.csv --out W/ana)

import os as _os
import pandas as pd
import numpy as np
import sys
import tifffile
from scipy.spatial import cKDTree
from skimage import measure

_W = _os.environ.get("W", ".")
f, s = sys.argv[1], int(sys.argv[2])
tr = pd.read_csv(_W + "/ana/tracks.csv")
truth = pd.read_csv(_W + "/exp/truth/tracks.csv")
truth["x_um"] = truth.x_image_um
g = tr[(tr.file == f) & (tr.segment == s)].sort_values("frame")
m = tifffile.imread(_W + "/exp/truth/masks/" + f.replace("_dic.", "_dic_labels."))
px = 0.8
rows = []
for _, r in g.iterrows():
    t = truth[(truth.file == f) & (truth.frame == r.frame)]
    d, i = cKDTree(t[["x_um", "y_um"]].to_numpy()).query([r.x_um, r.y_um], k=2)
    c = int(t.cell.iloc[i[0]])
    lab = m[int(r.frame)]
    rp = {p.label: p for p in measure.regionprops(lab)}
    p = rp.get(c + 1)
    rows.append(
        dict(
            frame=int(r.frame),
            particle=int(r.particle),
            x=round(r.x_um, 2),
            y=round(r.y_um, 2),
            area=r.area_px,
            cell=c,
            tx=round(t.x_um.iloc[i[0]], 2),
            ty=round(t.y_um.iloc[i[0]], 2),
            d=round(d[0], 2),
            cell2=int(t.cell.iloc[i[1]]),
            d2=round(d[1], 2),
            mask_area=p.area if p else 0,
            mask_cx=round(p.centroid[1] * px, 2) if p else np.nan,
        )
    )
print(pd.DataFrame(rows).to_string())
