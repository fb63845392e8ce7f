"""`standard` at larger time steps against `accurate`, at every point of Figs. 2 and 3
(docs/investigations/2026-12-24-time-step.md):

    cellwet reproduce fig2 fig3 --preset accurate --jobs 2 --out ACC
    cellwet reproduce fig2 fig3 --preset standard --jobs 2 --out STD
    cellwet reproduce fig2 fig3 --preset standard --set dt_s=0.04 --jobs 2 --out DT04
    python3 docs/investigations/2026-12-24-time-step.py ACC STD DT04 [DIR ...]
    python3 docs/investigations/2026-12-24-time-step.py all ALL_A ALL_B

``all``: two ``cellwet reproduce all`` folders, each figure's CSV row by row (the rows in the same
order: the same figures at the same parameters), the largest relative difference of speed and
H_eff per figure, the runs' summed wall (``timings.csv``) and the claims that hold in each.

Prints, for each folder after the first, each point's speed and H_eff against the first folder's
(``fig2.csv``, ``fig3.csv``), its model time to the steady rule, the largest gap, and the run
wall times that folder's ``timings.csv`` records for Figs. 2 and 3 (the sum over runs: the
queue's CPU-seconds).
"""

import sys
from pathlib import Path

import pandas as pd


def _points(folder: Path) -> pd.DataFrame:
    rows = []
    f2 = pd.read_csv(folder / "fig2.csv")
    for _, r in f2.iterrows():
        rows.append((f"Fig. 2, A = {r.adhesion_pN:g} pN", r.speed_um_per_s, r.effective_height_um, r.sim_time_s,
                     bool(r.steady)))
    f3 = pd.read_csv(folder / "fig3.csv")
    for _, r in f3.iterrows():
        if r.panel == "ab":
            name = f"Fig. 3a,b, h = {r.chamber_height_um:g} um"
        else:
            name = f"Fig. 3c,d, bottom {r.adhesion_pN:g} pN"
        rows.append((name, r.speed_um_per_s, r.effective_height_um, r.sim_time_s, bool(r.steady)))
    out = pd.DataFrame(rows, columns=["point", "v", "h_eff", "model_s", "steady"])
    # Fig. 3c,d's bottom 30 pN is Fig. 3a,b's h = 6 um run: count it once
    out = out[~out["point"].eq("Fig. 3c,d, bottom 30 pN")]
    return out.drop_duplicates("point").set_index("point")


def _queue_s(folder: Path) -> float:
    t = folder / "timings.csv"
    if not t.exists():
        return float("nan")
    df = pd.read_csv(t)
    df = df[df["figure"].isin(["fig2", "fig3"])]
    col = next((c for c in df.columns if c.startswith("wall")), None)
    return float(df[col].sum()) if col else float("nan")


def main(folders) -> None:
    ref = _points(folders[0])
    for f in folders[1:]:
        p = _points(f)
        print(f"\n{f} against {folders[0]} (runs' wall summed: {_queue_s(f):.0f} s; the reference's "
              f"{_queue_s(folders[0]):.0f} s)")
        print("| point | v um/s | reference v | gap v | H_eff um | gap H_eff | model s | steady |")
        print("|---|---|---|---|---|---|---|---|")
        gaps = []
        for name, r in ref.iterrows():
            if name not in p.index:
                print(f"| {name} | missing | | | | | | |")
                continue
            q = p.loc[name]
            gv, gh = q.v / r.v - 1, q.h_eff / r.h_eff - 1
            gaps.append(abs(gv))
            print(f"| {name} | {q.v:.5f} | {r.v:.5f} | {100 * gv:+.2f}% | {q.h_eff:.3f} | {100 * gh:+.2f}% | "
                  f"{q.model_s:.1f} | {q.steady} |")
        print(f"largest speed gap {100 * max(gaps):.2f}%, within 1% at {sum(g <= 0.01 for g in gaps)} of {len(gaps)}")


def compare_all(a: Path, b: Path) -> None:
    import json

    for f in sorted(a.glob("*.csv")):
        if f.name in ("timings.csv", "theory_vs_simulation.csv") or not (b / f.name).exists():
            continue
        x, y = pd.read_csv(f), pd.read_csv(b / f.name)
        if len(x) != len(y):
            print(f"{f.name}: {len(x)} rows against {len(y)}")
            continue
        both = x.steady.astype(bool) & y.steady.astype(bool)
        moving = both & (x.speed_um_per_s.abs() > 1e-6)  # a static cap's speed is rounding
        dv = (y.speed_um_per_s / x.speed_um_per_s - 1)[moving].abs().max()
        dh = (y.effective_height_um / x.effective_height_um - 1)[both].abs().max()
        line = (f"{f.name}: {len(x)} rows, {int(both.sum())} steady in both; there the speed differs by at most "
                f"{100 * dv:.2f}%, H_eff by {100 * dh:.2f}%")
        if x.contact_angle_deg.notna().any():
            line += f", the contact angle by {(y.contact_angle_deg - x.contact_angle_deg).abs().max():.2f} deg"
        other = ~both
        if other.any():
            line += (f"; not steady in one or both: {int(other.sum())} rows, speed by at most "
                     f"{100 * (y.speed_um_per_s / x.speed_um_per_s - 1)[other].abs().max():.2f}%")
        print(line)
    for d in (a, b):
        t = pd.read_csv(d / "timings.csv")
        claims = json.loads((d / "claims.json").read_text())
        rows = claims["claims"] if isinstance(claims, dict) else claims
        held = sum(1 for c in rows if c.get("holds"))
        print(f"{d}: {len(t)} runs, summed wall {t['wall_s'].sum():.0f} s, {held} of {len(rows)} claims hold")


if __name__ == "__main__":
    if sys.argv[1] == "all":
        compare_all(Path(sys.argv[2]), Path(sys.argv[3]))
    else:
        main([Path(a) for a in sys.argv[1:]])
