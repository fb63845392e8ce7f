"""``cellwet reproduce FIGURE|all``: each figure's runs through the sweep runner, then
``<figure>.csv``, ``<figure>.png`` and the claims in ``claims.json``."""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.outputs import (atomic_write_text, markdown_table, prepare_out_dir, provenance, releases_out_dirs,
                             save_figure, write_csv, write_json)
from cellwet.paper.figures import FIGURES, Figure
from cellwet.sim.sweep import require_scheduler_support, run_sweep

TABLE_COLUMNS = ["speed_um_per_s", "effective_height_um", "cell_length_um", "contact_length_bottom_um",
                 "contact_length_top_um", "contact_ratio_bottom_over_top", "contact_angle_deg",
                 "contact_angle_at_face_deg", "speed_scatter_um_per_s",
                 "mean_flow_in_cell_frame_um_per_s", "shear_variation", "shear_variation_cell_frame", "lambda_beta_pN",
                 "predicted_speed_um_per_s", "steady", "sim_time_s", "error"]
# timings vary from run to run: kept apart in timings.csv, so that the same inputs give
# byte-identical figure tables
TIMING_COLUMNS = ["wall_s"]


def figure_table(fig: Figure, results: list[dict]) -> pd.DataFrame:
    rows = []
    for r in results:
        labels = {k: r[k] for k in r if k not in TABLE_COLUMNS and not isinstance(r[k], (list, dict))
                  and k in _label_keys(fig)}
        rows.append({**labels, **{c: r.get(c) for c in TABLE_COLUMNS}})
    df = pd.DataFrame(rows)
    for c in TABLE_COLUMNS[:-1]:
        if c in df and c != "steady":
            df[c] = pd.to_numeric(df[c], errors="coerce")
    return df


def timing_table(fig: Figure, name: str, results: list[dict]) -> pd.DataFrame:
    """The runs' wall times (``figure``, the run's labels, ``wall_s``), apart from the tables."""
    keys = sorted(_label_keys(fig))
    rows = [{"figure": name, **{k: r.get(k) for k in keys if k in r},
             **{c: r.get(c) for c in TIMING_COLUMNS}} for r in results]
    return pd.DataFrame(rows)


def _label_keys(fig: Figure) -> set[str]:
    keys = set()
    for s in fig.specs("standard"):
        keys |= {k for k, _ in s.labels}
    return keys


def stopped_runs_evidence(df: pd.DataFrame, label_keys: list[str], max_chars: int = 800) -> str:
    """"k of n runs stopped: <run's labels>: <first clause of its message>; ..." for a figure table
    with an ``error`` column (empty for a run that finished)."""
    err = df["error"].fillna("").astype(str)
    bad = df[err != ""]
    keys = [k for k in label_keys if k in df]
    parts = []
    for _, r in bad.iterrows():
        label = ", ".join(f"{k} = {r[k]:g}" if isinstance(r[k], float) else f"{k} = {r[k]}"
                          for k in keys if not pd.isna(r[k]))
        parts.append(f"{label}: {str(r['error']).split(';')[0].split(' (step')[0]}")
    text = f"{len(bad)} of {len(df)} runs stopped: " + "; ".join(parts)
    return text if len(text) <= max_chars else text[:max_chars - 3] + "..."


def plot_figure(fig: Figure, df: pd.DataFrame, results: list[dict], path: Path) -> None:
    f, axes = plt.subplots(1, 3, figsize=(15, 4))
    groups = df.groupby(fig.series, sort=True) if fig.series and fig.series in df else [("", df)]
    xnames: list[str] = []
    for i, (name, g) in enumerate(groups):
        x = fig.x if fig.x in g and g[fig.x].notna().any() else next(
            c for c in ("adhesion_pN", "chamber_height_um") if c in g and g[c].notna().any())
        g = g.sort_values(x)
        c = plt.cm.tab10(i % 10)
        xname = x.replace("_um", " (um)").replace("_pN", " (pN)").replace("_", " ")
        xnames.append(xname)
        lab = f"{fig.series} {name}" + (f" (x: {xname})" if x != fig.x else "") if fig.series else None
        axes[0].plot(g[x], 60 * g.speed_um_per_s, "o-", color=c, label=lab)
        axes[1].plot(g[x], g.effective_height_um, "^-", color=c)
    for ax in axes[:2]:
        ax.set_xlabel(" / ".join(dict.fromkeys(xnames)))
    axes[0].set_ylabel("speed (um/min)")
    axes[1].set_ylabel("H_eff (um)")
    if fig.series:
        axes[0].legend(fontsize=7)
    # shapes to scale, stacked
    off = 0.0
    for r in results:
        pts = np.asarray(r.get("outline_um") or [])
        if len(pts) == 0:
            continue
        pts = pts - [pts[:, 0].mean(), pts[:, 1].min()]
        axes[2].plot(pts[:, 0], pts[:, 1] + off, lw=1)
        lab = ", ".join(f"{k}={r[k]}" for k in sorted(_label_keys(fig)) if k in r)
        axes[2].text(pts[:, 0].max() + 1, off + 1, lab, fontsize=6)
        off += pts[:, 1].max() + 2
    axes[2].set_aspect("equal")
    axes[2].set_xlabel("x (um)")
    axes[2].set_title("outlines (phi = 1/2), to scale")
    f.suptitle(fig.title)
    f.tight_layout()
    save_figure(f, path, dpi=100)
    plt.close(f)


@releases_out_dirs
def reproduce(names: list[str], *, out: str | Path, preset: str = "standard", jobs: int = 1,
              force: bool = False, resume: bool = True, scheduler=None) -> dict:
    if names == ["all"]:
        names = list(FIGURES)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise CellwetError(f"figure {unknown[0]!r}: expected one of {', '.join(FIGURES)} or all")
    if scheduler is not None:
        require_scheduler_support()
    outp = prepare_out_dir(out, force=force, resume=resume)
    all_claims = []
    tables = {}
    timings = []
    where = f"on the Dask cluster {scheduler}" if scheduler is not None else f"on {jobs} process(es)"
    logging.getLogger(__name__).info("reproduce: %d figure(s) %s", len(names), where)
    # one sweep over every figure's runs, the costliest first: figure by figure, each figure's
    # last run held the next figure's start with the other processes idle
    specs = {n: FIGURES[n].specs(preset) for n in names}
    flat = run_sweep([s for n in names for s in specs[n]], outp / "cache", jobs=jobs, scheduler=scheduler)
    at = 0
    for n in names:
        fig = FIGURES[n]
        results, at = flat[at:at + len(specs[n])], at + len(specs[n])
        df = figure_table(fig, results)
        tables[n] = df
        write_csv(outp / f"{n}.csv", df)
        timings.append(timing_table(fig, n, results))
        plot_figure(fig, df, results, outp / f"{n}.png")
        if n == "fig4" and "friction_Pa_s_per_um" in df and (df.get("panel") == "a").any():
            plot_speed_map(df[df.panel == "a"], outp / "fig4_map.png")
        if any(r.get("flow_field") for r in results) and n == "s4":
            plot_flow_fields(results, outp / f"{n}_flow.png", label_keys=sorted(_label_keys(fig)))
        ok = df[df["error"].fillna("") == ""]
        claims = fig.claims(ok) if len(ok) == len(df) else [
            {"id": f"{n}-runs", "claim": "all runs of the figure finished", "holds": False,
             "evidence": stopped_runs_evidence(df, sorted(_label_keys(fig)))}]
        for c in claims:
            c["figure"] = n
        all_claims += claims
    pred = theory_table(tables)
    if len(pred):
        write_csv(outp / "theory_vs_simulation.csv", pred)
        plot_theory_vs_simulation(pred, outp / "theory_vs_simulation.png")
    write_csv(outp / "timings.csv", pd.concat(timings, ignore_index=True))
    write_json(outp / "claims.json", all_claims)
    atomic_write_text(outp / "claims.md", claims_markdown(all_claims, preset=preset))
    write_json(outp / "run.json", provenance(command="reproduce", figures=names, preset=preset,
                                             scheduler=None if scheduler is None else str(scheduler)))
    return {"claims": all_claims}


def plot_speed_map(df: pd.DataFrame, path: Path) -> None:
    """Fig. 4a: steady speed over adhesion x substrate friction (log-spaced), as a colour map."""
    m = df.pivot_table(index="adhesion_pN", columns="friction_Pa_s_per_um", values="speed_um_per_s")
    f, ax = plt.subplots(figsize=(6, 4.5))
    im = ax.imshow(60 * m.to_numpy(), origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(m.shape[1]), [f"{v:g}" for v in m.columns])
    ax.set_yticks(range(m.shape[0]), [f"{v:g}" for v in m.index])
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            ax.text(j, i, f"{60 * m.iat[i, j]:.1f}", ha="center", va="center", fontsize=7, color="w")
    ax.set_xlabel("substrate friction xi_s (Pa s/um)")
    ax.set_ylabel("adhesion A (pN)")
    f.colorbar(im, ax=ax, label="speed (um/min)")
    ax.set_title("Fig. 4a: speed map")
    f.tight_layout()
    save_figure(f, path, dpi=110)
    plt.close(f)


def plot_flow_fields(results: list[dict], path: Path, *, label_keys: list[str]) -> None:
    """One panel per run: the cell (phi = 1/2), the substrates and the flow in the cell's frame."""
    runs = [r for r in results if r.get("flow_field")]
    f, axes = plt.subplots(len(runs), 1, figsize=(8, 2.6 * len(runs)), squeeze=False)
    for ax, r in zip(axes[:, 0], runs):
        ff = r["flow_field"]
        x, y = np.asarray(ff["x_um"]), np.asarray(ff["y_um"])
        phi = np.asarray(ff["phi"])
        ax.contourf(x, y, np.asarray(ff["substrate"]), levels=[0.5, 2], colors=["0.8"])
        ax.contour(x, y, phi, levels=[0.5], colors="k", linewidths=1)
        m = phi > 0.1
        ux, uy = np.asarray(ff["ux_cell_frame_um_per_s"]), np.asarray(ff["uy_um_per_s"])
        X, Y = np.meshgrid(x, y)
        ax.quiver(X[m], Y[m], ux[m], uy[m], color="tab:blue", scale_units="xy", angles="xy",
                  scale=max(float(np.hypot(ux[m], uy[m]).max()), 1e-9) / 2.0, width=0.002)
        ax.set_aspect("equal")
        ax.set_ylabel("y (um)")
        lab = ", ".join(f"{k}={r[k]}" for k in label_keys if k in r)
        ax.set_title(f"{lab}: v = {60 * r['speed_um_per_s']:.3g} um/min; arrows: flow in the cell frame", fontsize=8)
    axes[-1, 0].set_xlabel("x (um)")
    f.tight_layout()
    save_figure(f, path, dpi=110)
    plt.close(f)


def claims_markdown(claims: list[dict], *, preset: str) -> str:
    """The claims as a markdown table (figure, claim, holds, evidence)."""
    df = pd.DataFrame([{"figure": c["figure"], "claim": c["claim"],
                        "result": "holds" if c["holds"] else "**fails**",
                        "evidence": str(c["evidence"])} for c in claims],
                      columns=["figure", "claim", "result", "evidence"])
    n_ok = sum(bool(c["holds"]) for c in claims)
    table = markdown_table(df, {k: "{" + k + "}" for k in df.columns})
    return f"# Paper claims, preset `{preset}`: {n_ok} of {len(claims)} hold\n\n{table}\n"


def theory_table(tables: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Simulated speeds of Figs. 2 and 3 beside Eq. 6 applied to each run's own shape
    (``v = lambda beta / (4 nu H_eff)``, :func:`cellwet.sim.front_stress.front_stress_prediction`)."""
    parts = []
    for name in ("fig2", "fig3"):
        d = tables.get(name)
        if d is None or "predicted_speed_um_per_s" not in d or d.predicted_speed_um_per_s.isna().all():
            continue
        d = d.copy()
        d["figure"] = name if name == "fig2" else "fig3" + d.get("panel", pd.Series("", index=d.index)).astype(str)
        d["ratio_simulated_over_predicted"] = d.speed_um_per_s / d.predicted_speed_um_per_s
        parts.append(d)
    if not parts:
        return pd.DataFrame()
    cols = ["figure", "adhesion_pN", "chamber_height_um", "effective_height_um", "lambda_beta_pN",
            "speed_um_per_s", "predicted_speed_um_per_s", "ratio_simulated_over_predicted"]
    out = pd.concat(parts, ignore_index=True)
    return out[[c for c in cols if c in out]]


def plot_theory_vs_simulation(df: pd.DataFrame, path: Path) -> None:
    f, ax = plt.subplots(figsize=(5, 4.5))
    for i, (name, g) in enumerate(df.groupby("figure")):
        ax.scatter(60 * g.predicted_speed_um_per_s, 60 * g.speed_um_per_s, label=name, color=plt.cm.tab10(i))
    hi = 60 * float(np.nanmax(df[["speed_um_per_s", "predicted_speed_um_per_s"]].to_numpy()))
    lo = min(0.0, 60 * float(np.nanmin(df[["speed_um_per_s", "predicted_speed_um_per_s"]].to_numpy())))
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="simulated = predicted")
    ax.set_xlabel("Eq. 6 from the run's shape, lambda beta / (4 nu H_eff) (um/min)")
    ax.set_ylabel("simulated speed (um/min)")
    ax.set_title("analytical model vs simulation")
    ax.legend(fontsize=8)
    f.tight_layout()
    save_figure(f, path, dpi=110)
    plt.close(f)
