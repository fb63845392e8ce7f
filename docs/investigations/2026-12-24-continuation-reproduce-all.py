"""Continuation over every run of `reproduce all` (2026-12-24-continuation-reproduce-all.md): per
figure, the runs continued from a neighbour, the model time and run wall summed cold and continued,
the largest speed change of a continued run against its cold run and how many exceed the steady
rule's 0.2%.

    cellwet reproduce all --jobs 1 --out COLD
    cellwet reproduce all --jobs 1 --continuation --out CONT
    python3 docs/investigations/2026-12-24-continuation-reproduce-all.py COLD CONT
"""

import sys

import pandas as pd

FIGURES = ["fig2", "fig3", "fig4", "s2", "s3", "s4", "s6", "s7", "s8", "s12"]


def main(cold: str, cont: str, tol_pct: float = 0.2) -> pd.DataFrame:
    tc, tw = pd.read_csv(f"{cold}/timings.csv"), pd.read_csv(f"{cont}/timings.csv")
    rows = []
    for f in FIGURES:
        a, b = pd.read_csv(f"{cold}/{f}.csv"), pd.read_csv(f"{cont}/{f}.csv")
        started = (tw[tw.figure == f].started_from != "cold").to_numpy()
        moving = a.speed_um_per_s.abs() > 1e-9  # a static cap's speed is round-off
        change = (100 * (b.speed_um_per_s / a.speed_um_per_s - 1)).where(moving)[started].abs()
        rows.append({"figure": f, "runs": len(a), "continued": int(started.sum()),
                     "model_s_cold": a.sim_time_s.sum(), "model_s_continued": b.sim_time_s.sum(),
                     "wall_s_cold": round(tc[tc.figure == f].wall_s.sum(), 1),
                     "wall_s_continued": round(tw[tw.figure == f].wall_s.sum(), 1),
                     "largest_change_pct": round(change.max(), 3) if change.notna().any() else None,
                     f"over_{tol_pct:g}_pct": int((change > tol_pct).sum())})
    return pd.DataFrame(rows)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    table = main(sys.argv[1], sys.argv[2])
    print(table.to_string(index=False))
    print(table.drop(columns=["figure", "largest_change_pct"]).sum().to_string())
