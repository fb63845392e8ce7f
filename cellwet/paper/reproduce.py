"""``cellwet reproduce FIGURE|all``: each figure's runs through the sweep runner, then
``<figure>.csv``, ``<figure>.png`` and the claims in ``claims.json``."""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.outputs import (atomic_write_text, markdown_table, prepare_out_dir, provenance,
                             refuse_entries_of_another_kind, releases_out_dirs, save_figure, write_csv, write_json)
from cellwet.paper.figures import FIGURES, Figure
from cellwet.sim.sweep import RunSpec, require_scheduler_support, run_sweep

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


def timing_table(fig: Figure, name: str, results: list[dict], *, continuation: bool = False) -> pd.DataFrame:
    """The runs' wall times (``figure``, the run's labels, ``wall_s``), apart from the tables; with
    ``continuation`` (a continued sweep) also what each run started from (``started_from``: the
    parent's cache key, or "cold", which a run a cold sweep cached also is) and its model time
    (``sim_time_s``). A cold sweep's table keeps its columns, whatever its cache holds."""
    keys = sorted(_label_keys(fig))
    rows = []
    for r in results:
        row = {"figure": name, **{k: r.get(k) for k in keys if k in r}, **{c: r.get(c) for c in TIMING_COLUMNS}}
        if continuation:
            row.update(started_from=r.get("started_from", "cold"), sim_time_s=r.get("sim_time_s"))
        rows.append(row)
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


def _axis_name(x: str) -> str:
    """A table column as an axis label with typeset units: ``chamber_height_um`` -> ``chamber height (µm)``."""
    from cellwet.report.style import UM, XI_S

    names = {"adhesion_pN": "adhesion $A$ (pN)", "chamber_height_um": f"chamber height ({UM})",
             "friction_Pa_s_per_um": f"substrate friction {XI_S} (Pa s/{UM})"}
    if x in names:
        return names[x]
    return (x.replace("_Pa_s_per_um", f" (Pa s/{UM})").replace("_um", f" ({UM})").replace("_pN", " (pN)")
            .replace("_s", " (s)").replace("_", " "))


def _run_label(key: str, value) -> str:
    """A run's label in a figure: ``A = 20 pN``, ``h = 6 µm``, else ``key = value``."""
    from cellwet.report.style import UM

    short = {"adhesion_pN": ("A", "pN"), "chamber_height_um": ("h", UM)}
    if key in short and isinstance(value, (int, float)):
        return f"{short[key][0]} = {value:g} {short[key][1]}"
    return f"{key} = {value}"


def plot_figure(fig: Figure, df: pd.DataFrame, results: list[dict], path: Path) -> None:
    """The figure as the paper's panels: speed and H_eff against each swept quantity, one pair of
    axes per quantity (Fig. 3: the height sweep in a,b, the adhesion sweep in c,d), and the runs'
    outlines to scale; fonts >= 7 pt at the saved size, units typeset."""
    from cellwet.report.style import HEFF, TWO_COLUMN_IN, UM, UM_PER_MIN, paper_style

    groups = list(df.groupby(fig.series, sort=True)) if fig.series and fig.series in df else [("", df)]
    swept = []
    for name, g in groups:
        x = fig.x if fig.x in g and g[fig.x].notna().any() else next(
            (c for c in ("adhesion_pN", "chamber_height_um") if c in g and g[c].notna().any()), fig.x)
        swept.append((name, g, x))
    xs = list(dict.fromkeys(x for _, _, x in swept))
    with paper_style():
        f = plt.figure(figsize=(TWO_COLUMN_IN, 2.4 * len(xs) + 0.3))
        gs = f.add_gridspec(len(xs), 3, width_ratios=(1, 1, 1.2))
        letters = iter("abcdefghijklmnop")
        rows = {}
        for k, x in enumerate(xs):
            a0, a1 = f.add_subplot(gs[k, 0]), f.add_subplot(gs[k, 1])
            rows[x] = (a0, a1)
            for ax, label in ((a0, f"speed ({UM_PER_MIN})"), (a1, f"{HEFF} ({UM})")):
                ax.set_xlabel(_axis_name(x))
                ax.set_ylabel(label)
                ax.set_title(next(letters), loc="left", fontweight="bold")
        for i, (name, g, x) in enumerate(swept):
            g = g.sort_values(x)
            c = plt.cm.tab10(i % 10)
            lab = f"{fig.series} {name}" if fig.series else None
            a0, a1 = rows[x]
            a0.plot(g[x], 60 * g.speed_um_per_s, "o-", color=c, label=lab)
            a1.plot(g[x], g.effective_height_um, "^-", color=c)
        if fig.series and len(xs) < len(swept):  # several series share an axis: name them
            for a0, _ in rows.values():
                if a0.get_legend_handles_labels()[0]:
                    a0.legend(frameon=False)
        # shapes to scale, stacked
        ax = f.add_subplot(gs[:, 2])
        shapes = []
        for r in results:
            pts = np.asarray(r.get("outline_um") or [])
            if len(pts):
                lab = ", ".join(_run_label(k, r[k]) for k in sorted(_label_keys(fig))
                                if k in r and k != "panel" and not (isinstance(r[k], float) and np.isnan(r[k])))
                shapes.append((pts - [pts[:, 0].mean(), pts[:, 1].min()], lab))
        # the labels in one column right of every outline, inside the axes (none crosses a shape)
        x_lab = max((p[:, 0].max() for p, _ in shapes), default=0.0) + 2.0
        off = 0.0
        for pts, lab in shapes:
            ax.plot(pts[:, 0], pts[:, 1] + off, lw=0.8)
            ax.text(x_lab, off + 0.5 * pts[:, 1].max(), lab, fontsize=7, va="center")
            off += pts[:, 1].max() + 2
        if shapes:
            ax.set_xlim(min(p[:, 0].min() for p, _ in shapes) - 1.0,
                        x_lab + 1.2 * max(len(lab) for _, lab in shapes) + 1.0)
        ax.set_aspect("equal")
        ax.set_xlabel(f"x ({UM})")
        ax.set_ylabel(f"y ({UM}), stacked")
        ax.set_title(rf"{next(letters)}  outlines ($\phi$ = 1/2), to scale", loc="left")
        f.suptitle(fig.title)
        f.tight_layout()
        save_figure(f, path, dpi=300)
    plt.close(f)


def figure_specs(names: list[str], preset: str, sets: dict | None = None, *,
                 where: str = "--set") -> dict[str, list[RunSpec]]:
    """Each figure's runs, with ``sets`` (a reading's overrides, ``--set``) applied to every run,
    each run's scene built (so that a bad value is refused before any folder is made).

    A key that a figure's own runs set (the quantity it sweeps, or one it fixes such as Fig. 3c,d's
    height) is refused: overriding it would void the figure. ``where`` names the overrides' source
    in messages (``--set``, or a matrix file's reading)."""
    from cellwet.sim.params import PRESETS

    if preset not in PRESETS:  # the runs' scenes are built only for figures whose specs ask for one
        raise CellwetError(f"--preset {preset}: not a preset ({', '.join(PRESETS)})")
    sets = dict(sets or {})
    out = {}
    for n in names:
        specs = FIGURES[n].specs(preset)
        if sets:
            clash = sorted({k for s in specs for k, _ in s.sets} & set(sets))
            if clash:
                raise CellwetError(f"{where} {clash[0]}: figure {n} sets {clash[0]} in its own runs (it sweeps or "
                                   f"fixes it); a reading may set only keys the figure leaves at their defaults")
            specs = [RunSpec(s.scene, tuple(sorted({**sets, **dict(s.sets)}.items())), s.preset, s.labels)
                     for s in specs]
            for s in specs:
                try:
                    s.resolved()
                except CellwetError as exc:
                    raise CellwetError(f"{where}: figure {n}: {exc}") from None
        out[n] = specs
    return out


def _check_names(names: list[str]) -> list[str]:
    if names == ["all"]:
        return list(FIGURES)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise CellwetError(f"figure {unknown[0]!r}: expected one of {', '.join(FIGURES)} or all")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:  # its claims would be counted twice
        raise CellwetError(f"figure {twice[0]}: named twice; name each figure once")
    return names


@releases_out_dirs
def reproduce(names: list[str], *, out: str | Path, preset: str = "standard", jobs: int = 1,
              force: bool = False, resume: bool = True, scheduler=None, sets: dict | None = None,
              continuation: bool = False) -> dict:
    """Run the figures' sweeps and write each figure's table, plot and claims.

    ``sets``: overrides applied to every run of every figure (``cellwet reproduce --set``; a
    reading of the paper, docs/paper-figures.md "Readings"); recorded in claims.json, claims.md and
    run.json, and part of every run's cache key. ``continuation`` (``--continuation``; off by
    default): each run starts from its nearest finished neighbour's steady state
    (:func:`cellwet.sim.sweep.run_sweep`; docs/continuation.md), each run's ``started_from`` in
    timings.csv, the choice in run.json."""
    names = _check_names(names)
    sets = dict(sets or {})
    if continuation and scheduler is not None:  # before any folder is made
        raise CellwetError("--continuation with --scheduler: continuation runs on local processes only; drop one")
    if scheduler is not None:
        require_scheduler_support(scheduler)
    specs = figure_specs(names, preset, sets)
    outp = prepare_out_dir(out, force=force, resume=resume)
    refuse_entries_of_another_kind(outp, folders=["cache"], files=["run.json", *figure_files(names)])
    where = f"on the Dask cluster {scheduler}" if scheduler is not None else f"on {jobs} process(es)"
    logging.getLogger(__name__).info("reproduce: %d figure(s) %s", len(names), where)
    # one sweep over every figure's runs, the costliest first: figure by figure, each figure's
    # last run held the next figure's start with the other processes idle
    flat = run_sweep([s for n in names for s in specs[n]], outp / "cache", jobs=jobs, scheduler=scheduler,
                     continuation=continuation)
    all_claims = write_figures(outp, names, specs, flat, preset=preset, sets=sets, continuation=continuation)
    write_json(outp / "run.json", provenance(command="reproduce", figures=names, preset=preset, sets=sets,
                                             scheduler=None if scheduler is None else str(scheduler),
                                             continuation=continuation))
    return {"claims": all_claims}


def figure_files(names: list[str]) -> list[str]:
    """The names of the files :func:`write_figures` may write for the figures ``names``."""
    extra = {"fig4": ["fig4_map.png"], "s4": ["s4_flow.png"]}
    theory = ["theory_vs_simulation.csv", "theory_vs_simulation.png"] if {"fig2", "fig3"} & set(names) else []
    return ([f for n in names for f in (f"{n}.csv", f"{n}.png", *extra.get(n, []))] + theory
            + ["timings.csv", "claims.json", "claims.md"])


def write_figures(outp: Path, names: list[str], specs: dict[str, list[RunSpec]], flat: list[dict], *,
                  preset: str, sets: dict, written: list[str] | None = None,
                  continuation: bool = False) -> list[dict]:
    """The figures' tables, plots, the theory comparison and the claims (claims.json, claims.md)
    from the sweep's results ``flat`` (in the order of ``specs``); returns the claims. ``written``
    (optional) gets the name of each file written into ``outp``; ``continuation``: the sweep was
    continued (:func:`timing_table`'s columns)."""
    def target(name: str) -> Path:
        if written is not None:
            written.append(name)
        return outp / name

    all_claims = []
    tables = {}
    timings = []
    at = 0
    for n in names:
        fig = FIGURES[n]
        results, at = flat[at:at + len(specs[n])], at + len(specs[n])
        df = figure_table(fig, results)
        tables[n] = df
        write_csv(target(f"{n}.csv"), df)
        timings.append(timing_table(fig, n, results, continuation=continuation))
        plot_figure(fig, df, results, target(f"{n}.png"))
        if n == "fig4" and "friction_Pa_s_per_um" in df and (df.get("panel") == "a").any():
            plot_speed_map(df[df.panel == "a"], target("fig4_map.png"))
        if any(r.get("flow_field") for r in results) and n == "s4":
            plot_flow_fields(results, target(f"{n}_flow.png"), label_keys=sorted(_label_keys(fig)))
        ok = df[df["error"].fillna("") == ""]
        claims = fig.claims(ok) if len(ok) == len(df) else [
            {"id": f"{n}-runs", "claim": "all runs of the figure finished", "holds": False,
             "evidence": stopped_runs_evidence(df, sorted(_label_keys(fig)))}]
        # a run stopped by its time limit before the steady rule held stands in by its last window;
        # a claim that does not count its own runs (figures.claim's runs) counts its figure's
        unsteady = int((~ok["steady"].fillna(False).astype(bool)).sum()) if "steady" in ok else 0
        for c in claims:
            c["figure"] = n
            c["sets"] = dict(sets)
            if "runs_not_steady" not in c:
                c.update(runs=len(df), runs_not_steady=unsteady, runs_scope="figure")
        all_claims += claims
    pred = theory_table(tables)
    if len(pred):
        write_csv(target("theory_vs_simulation.csv"), pred)
        plot_theory_vs_simulation(pred, target("theory_vs_simulation.png"))
    write_csv(target("timings.csv"), pd.concat(timings, ignore_index=True))
    write_json(target("claims.json"), all_claims)
    atomic_write_text(target("claims.md"), claims_markdown(all_claims, preset=preset, sets=sets))
    return all_claims


def plot_speed_map(df: pd.DataFrame, path: Path) -> None:
    """Fig. 4a: steady speed over adhesion x substrate friction (log-spaced), as a colour map."""
    from cellwet.report.style import ONE_COLUMN_IN, UM, UM_PER_MIN, XI_S, paper_style

    m = df.pivot_table(index="adhesion_pN", columns="friction_Pa_s_per_um", values="speed_um_per_s")
    with paper_style():
        f, ax = plt.subplots(figsize=(ONE_COLUMN_IN + 0.8, 3.0))
        im = ax.imshow(60 * m.to_numpy(), origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(m.shape[1]), [f"{v:g}" for v in m.columns], rotation=45)
        ax.set_yticks(range(m.shape[0]), [f"{v:g}" for v in m.index])
        for i in range(m.shape[0]):
            for j in range(m.shape[1]):
                ax.text(j, i, f"{60 * m.iat[i, j]:.1f}", ha="center", va="center", fontsize=7, color="w")
        ax.set_xlabel(f"substrate friction {XI_S} (Pa s/{UM})")
        ax.set_ylabel("adhesion $A$ (pN)")
        f.colorbar(im, ax=ax, label=f"speed ({UM_PER_MIN})")
        ax.set_title("Fig. 4a: speed map", loc="left")
        f.tight_layout()
        save_figure(f, path, dpi=300)
    plt.close(f)


def plot_flow_fields(results: list[dict], path: Path, *, label_keys: list[str]) -> None:
    """One panel per run: the cell (phi = 1/2), the substrates and the flow in the cell's frame,
    the arrows inside the cell (phi > 1/2), one arrow scale for all panels (the key in µm/min)."""
    from cellwet.report.style import TWO_COLUMN_IN, UM, UM_PER_MIN, paper_style

    runs = [r for r in results if r.get("flow_field")]
    vmax = 0.0
    for r in runs:
        ff = r["flow_field"]
        m = np.asarray(ff["phi"]) > 0.5
        if m.any():
            vmax = max(vmax, 60 * float(np.hypot(np.asarray(ff["ux_cell_frame_um_per_s"])[m],
                                                 np.asarray(ff["uy_um_per_s"])[m]).max()))
    with paper_style():
        f, axes = plt.subplots(len(runs), 1, figsize=(TWO_COLUMN_IN, 2.0 * len(runs) + 0.3), squeeze=False)
        for ax, r in zip(axes[:, 0], runs):
            ff = r["flow_field"]
            x, y = np.asarray(ff["x_um"]), np.asarray(ff["y_um"])
            phi = np.asarray(ff["phi"])
            ax.contourf(x, y, np.asarray(ff["substrate"]), levels=[0.5, 2], colors=["0.8"])
            ax.contour(x, y, phi, levels=[0.5], colors="k", linewidths=1)
            m = phi > 0.5
            ux, uy = 60 * np.asarray(ff["ux_cell_frame_um_per_s"]), 60 * np.asarray(ff["uy_um_per_s"])
            X, Y = np.meshgrid(x, y)
            spacing = float(np.median(np.diff(x))) if len(x) > 1 else 1.0
            if vmax > 0 and m.any():
                # the longest arrow of all panels spans two grid spacings: arrows stay inside the cell
                q = ax.quiver(X[m], Y[m], ux[m], uy[m], color="tab:blue", scale_units="xy", angles="xy",
                              scale=vmax / (2 * spacing), width=0.002)
                key = float(f"{vmax:.1g}")
                ax.quiverkey(q, 0.88, 1.05, key, f"{key:g} {UM_PER_MIN}", labelpos="E", coordinates="axes",
                             fontproperties={"size": 7})
            ax.set_aspect("equal")
            ax.set_ylabel(f"y ({UM})")
            lab = ", ".join(f"{k} = {r[k]}" for k in label_keys if k in r)
            ax.set_title(f"{lab}: v = {60 * r['speed_um_per_s']:.3g} {UM_PER_MIN}; arrows: flow in the cell frame",
                         loc="left")
        axes[-1, 0].set_xlabel(f"x ({UM})")
        f.tight_layout()
        save_figure(f, path, dpi=300)
    plt.close(f)


def steadiness_note(claim: dict) -> str:
    """``"; of the figure's N runs, K not steady by their time limit ..."`` for a claim counted by its
    figure (``runs_scope`` "figure") whose runs the time limit stopped before the steady rule held
    (their last window stands in), else "" (a claim that counts its own runs says so in its evidence)."""
    k = claim.get("runs_not_steady") or 0
    return (f"; of the figure's {claim.get('runs')} runs, {k} not steady by their time limit (their last "
            "window stands in)" if k and claim.get("runs_scope") == "figure" else "")


def claims_markdown(claims: list[dict], *, preset: str, sets: dict | None = None) -> str:
    """The claims as a markdown table (figure, claim, holds, evidence), under a title that names
    the preset and the overrides (``sets``) every run had."""
    df = pd.DataFrame([{"figure": c["figure"], "claim": c["claim"],
                        "result": "holds" if c["holds"] else "**fails**",
                        "evidence": str(c["evidence"]) + steadiness_note(c)} for c in claims],
                      columns=["figure", "claim", "result", "evidence"])
    n_ok = sum(bool(c["holds"]) for c in claims)
    table = markdown_table(df, {k: "{" + k + "}" for k in df.columns})
    over = ("; every run with " + ", ".join(f"`{k} = {v}`" for k, v in sorted(sets.items()))) if sets else ""
    return f"# Paper claims, preset `{preset}`{over}: {n_ok} of {len(claims)} hold\n\n{table}\n"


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
    from cellwet.report.style import ONE_COLUMN_IN, UM_PER_MIN, paper_style

    with paper_style():
        f, ax = plt.subplots(figsize=(ONE_COLUMN_IN, 3.0))
        for i, (name, g) in enumerate(df.groupby("figure")):
            ax.scatter(60 * g.predicted_speed_um_per_s, 60 * g.speed_um_per_s, label=name, color=plt.cm.tab10(i),
                       s=14)
        hi = 60 * float(np.nanmax(df[["speed_um_per_s", "predicted_speed_um_per_s"]].to_numpy()))
        lo = min(0.0, 60 * float(np.nanmin(df[["speed_um_per_s", "predicted_speed_um_per_s"]].to_numpy())))
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="simulated = predicted")
        ax.set_xlabel(r"Eq. 6, $\lambda\beta / (4 \nu H_\mathrm{eff})$" + f" ({UM_PER_MIN})")
        ax.set_ylabel(f"simulated speed ({UM_PER_MIN})")
        ax.set_title("analytical model vs simulation", loc="left")
        ax.legend(frameon=False)
        f.tight_layout()
        save_figure(f, path, dpi=300)
    plt.close(f)
