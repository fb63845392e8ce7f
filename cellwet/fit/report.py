"""A fit's files: posterior.csv, summary.csv, design.csv, data.csv, predictive.csv, fit.json,
corner.png, predictive.png and fit.md (the forwardable summary). Every file is written atomically
(:mod:`cellwet.outputs`); the caller stages the folder (:class:`cellwet.outputs.OutDir`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from cellwet.outputs import atomic_write_text, markdown_table, save_figure, write_csv, write_json

LABELS = {"vx_um_per_s": "V_x (um/s)", "contact_ratio_bottom_over_top": "contact ratio bottom/top"}


def corner_figure(posterior: pd.DataFrame, names, truth: dict | None = None, *, max_points: int = 4000):
    """Pairwise scatter below the diagonal, histograms on it (matplotlib only)."""
    from matplotlib.figure import Figure

    d = len(names)
    fig = Figure(figsize=(2.4 * d + 0.6, 2.4 * d + 0.6))
    axes = fig.subplots(d, d, squeeze=False)
    x = posterior[list(names)].to_numpy(float)
    sub = x[np.linspace(0, len(x) - 1, min(max_points, len(x))).astype(int)]
    for i in range(d):
        for j in range(d):
            ax = axes[i][j]
            if j > i:
                ax.set_axis_off()
                continue
            if i == j:
                ax.hist(x[:, i], bins=40, color="0.4")
                for q in np.quantile(x[:, i], [0.025, 0.5, 0.975]):
                    ax.axvline(q, color="C0", lw=0.8, ls="--" if q != np.median(x[:, i]) else "-")
                ax.set_yticks([])
            else:
                ax.plot(sub[:, j], sub[:, i], ".", ms=1.5, alpha=0.3, color="0.2")
            if truth:
                if names[j] in truth:
                    ax.axvline(truth[names[j]], color="C3", lw=0.8)
                if i != j and names[i] in truth:
                    ax.axhline(truth[names[i]], color="C3", lw=0.8)
            if i == d - 1:
                ax.set_xlabel(names[j], fontsize=8)
            if j == 0 and i > 0:
                ax.set_ylabel(names[i], fontsize=8)
            ax.tick_params(labelsize=7)
    fig.suptitle("posterior (95% interval dashed)" + (", truth red" if truth else ""), fontsize=9)
    fig.tight_layout()
    return fig


def predictive_figure(predictive: pd.DataFrame, cells: pd.DataFrame | None = None):
    """Per observable: the day values (dots), their mean +/- SEM (black) and the model's 95% band
    over the posterior (blue) per condition."""
    from matplotlib.figure import Figure

    obs = list(dict.fromkeys(predictive["observable"]))
    fig = Figure(figsize=(5.5 * len(obs), 3.8))
    axes = fig.subplots(1, len(obs), squeeze=False)[0]
    for ax, o in zip(axes, obs):
        p = predictive[predictive["observable"] == o].reset_index(drop=True)
        xs = np.arange(len(p))
        ax.bar(xs, p["model_q97_5"] - p["model_q2_5"], bottom=p["model_q2_5"], width=0.5, color="C0", alpha=0.35,
               label="model 95% band")
        ax.plot(xs, p["model_median"], "_", color="C0", ms=18)
        if "day_values" in p:
            for k, dv in enumerate(p["day_values"]):
                vals = [float(t.split(":")[1]) for t in str(dv).split(";") if ":" in t]
                ax.plot(np.full(len(vals), k) + 0.15, vals, "o", ms=3, color="0.5",
                        label="day values" if k == 0 else None)
        ax.errorbar(xs - 0.15, p["data_mean"], yerr=p["data_sem"], fmt="o", color="k", ms=4, capsize=3,
                    label="mean of days +/- SEM")
        ax.set_xticks(xs)
        ax.set_xticklabels([f"h {h:g}\n{c}" for h, c in zip(p["chamber_height_um"], p["bottom_coating"])],
                           fontsize=8)
        ax.set_ylabel(LABELS.get(o, o))
        ax.legend(fontsize=7)
    fig.suptitle("posterior predictive per condition", fontsize=9)
    fig.tight_layout()
    return fig


def fit_markdown(res) -> str:
    """fit.md: what was fitted, which parameters are identified, correlations, residuals, checks."""
    info, cfg = res.info, res.config
    diag = info["diagnostics"]
    lines = ["# Fit of the chamber model", "",
             f"Config `{cfg.source}`, preset `{cfg.preset}`, observables {', '.join(cfg.observables)}; "
             f"{info['n_conditions']} condition(s), days as replicates ({cfg.likelihood_form} likelihood; "
             f"model error {100 * cfg.model_relative_error:g}% relative, from {cfg.model_relative_error_source}; "
             f"discrepancy {100 * cfg.discrepancy_relative:g}%).", "",
             "## Parameters", "",
             markdown_table(res.summary, {
                 "parameter": "{parameter}", "median": "{median:.4g}", "95% interval": "{q2_5:.4g} - {q97_5:.4g}",
                 "prior 95%": "{prior_q2_5:.4g} - {prior_q97_5:.4g} ({prior})",
                 "posterior / prior width": "{width_ratio_posterior_over_prior:.2f}",
                 "identification": "{identification}", "ESS": "{effective_sample_size:.0f}"}), "",
             "Identified: the posterior's 95% interval is under half the prior's; weakly: under 0.9 of it.", ""]
    corr = res.correlations
    pairs = [(a, b, corr.loc[a, b]) for i, a in enumerate(corr.index) for b in corr.index[i + 1:]]
    if pairs:
        lines += ["## Correlations", ""] + [f"- {a} vs {b}: {r:+.2f}" + ("  (strong: the data constrain a "
                                                                           "combination)" if abs(r) > 0.7 else "")
                                              for a, b, r in pairs] + [""]
    lines += ["## Conditions", "",
              markdown_table(res.predictive, {
                  "h (um)": "{chamber_height_um:g}", "bottom": "{bottom_coating}", "observable": "{observable}",
                  "days": "{n_days}", "cells": "{n_cells}",
                  "data (mean of days +/- SEM)": "{data_mean:.4g} +/- {data_sem:.2g}",
                  "model 95% band": "{model_q2_5:.4g} - {model_q97_5:.4g}",
                  "surrogate LOO": "{surrogate_loo_rmse:.2g}",
                  "standardised residual": "{standardised_residual:+.2f}"}), "",
              "Standardised residual: (data - model at the posterior median) / total sd (SEM over days, model "
              "error, surrogate LOO error, discrepancy).", "",
              "## Checks", "",
              f"- design: {info['design']['n_points']} points ({info['design']['refinement']}), "
              f"{info['design']['n_runs']} runs, {info['design']['n_runs_excluded']} excluded (not steady or "
              "failed; listed in design.csv and fit.json)",
              f"- sampler: {diag['n_walkers']} walkers x {diag['n_steps']} steps (burn {diag['burn']}), "
              f"acceptance {diag['acceptance_fraction_mean']:.2f} (min {diag['acceptance_fraction_min']:.2f}), "
              f"autocorrelation time {max(diag['autocorr_time_steps']):.1f} steps (chain > 50 tau: "
              f"{'yes' if diag['chain_over_50_tau'] else 'no: run longer for a reliable tau'})"]
    if info["excluded_data"]:
        lines.append("- data left out: " + "; ".join(
            f"h {e['chamber_height_um']:g} {e['bottom_coating']} {e['observable']} ({e['reason']})"
            for e in info["excluded_data"]))
    lines += ["- validation (docs/fit.md, \"Validation on known truths\"): the bundled synthetic experiment and a "
              "second one are recovered inside their 95% intervals; the surrogate's own predictive variance is not "
              "used (only its LOO error)", ""]
    return "\n".join(lines)


def write_fit(outp: Path, res, *, provenance: dict, truth: dict | None = None) -> list[str]:
    """Write every file of a fit into ``outp`` (a staged folder); returns their names."""
    outp = Path(outp)
    write_csv(outp / "posterior.csv", res.posterior)
    write_csv(outp / "summary.csv", res.summary)
    write_csv(outp / "design.csv", res.design)
    write_csv(outp / "data.csv", res.data)
    pred = res.predictive.merge(res.data[["chamber_height_um", "bottom_coating", "observable", "day_values"]],
                                on=["chamber_height_um", "bottom_coating", "observable"], how="left")
    write_csv(outp / "predictive.csv", pred)
    write_json(outp / "fit.json", {**res.info, "config": res.config.to_dict(), "provenance": provenance})
    save_figure(corner_figure(res.posterior, list(res.config.names), truth), outp / "corner.png", dpi=110)
    save_figure(predictive_figure(pred), outp / "predictive.png", dpi=110)
    atomic_write_text(outp / "fit.md", fit_markdown(res))
    return ["posterior.csv", "summary.csv", "design.csv", "data.csv", "predictive.csv", "fit.json", "corner.png",
            "predictive.png", "fit.md"]
