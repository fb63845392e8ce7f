# part of docs/investigations/2026-12-24-slow-peg-speed-error.md; run from a working folder W holding
# W/exp (cellwet synth --small --seed 2019 --out W/exp) and W/ana (cellwet analyze W/exp/manifest.csv --out W/ana)

import os as _os
import pandas as pd
from cellwet.analysis import tracking

_W = _os.environ.get("W", ".")
P = pd.read_csv(_W + "/paired.csv")
kw = dict(lag_s=45.0, frame_interval_s=7.5)
for lo, hi in [(0.0, 1.6), (0.0, 1.3), (0.7, 1.3), (0.75, 1.25)]:
    res = []
    for (f, s), g in P.groupby(["file", "segment"]):
        r = g.area_px / g.area_px.median()
        g = g.assign(encounter=((r < lo) | (r > hi)).to_numpy(), particle=0)
        c = tracking.cut_segments(g, min_frames=5)
        for s2, h in c.groupby("segment"):
            m = tracking.velocities(h, **kw)["vx_um_per_s"].mean()
            t = tracking.velocities(h.assign(x_um=h.true_x_um, y_um=h.true_y_um), **kw)["vx_um_per_s"].mean()
            res.append(
                dict(
                    h=h.chamber_height_um.iloc[0],
                    coat=h.bottom_coating.iloc[0],
                    m=m,
                    t=t,
                    flagged=int(g.encounter.sum()),
                )
            )
    R = pd.DataFrame(res).dropna()
    e = R.groupby(["h", "coat"]).apply(
        lambda d: pd.Series(dict(n=len(d), err=d.m.mean() / d.t.mean() - 1)), include_groups=False
    )
    print(
        f"area outside [{lo},{hi}] x segment median cut:",
        " ".join(f"{k[0]:g}{k[1]}: n={int(v.n)} {v.err:+.1%}" for k, v in e.iterrows()),
    )
