"""Every figure cellwet writes, rendered from small constructed data: not empty (many colours,
inked pixels), units typeset (µm in the axis labels, never "um"), no text under 7 pt at the saved
size, error bars defined, points and n on the ratio plot, a missing condition named, scale bars
on images, Fig. 3's two sweeps on their own axes."""

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.text import Text
from PIL import Image

from cellwet.analysis.io import write_ome_tiff


@pytest.fixture
def figures(monkeypatch):
    """The figures a plot function makes, kept open (its plt.close is a no-op here)."""
    kept = []
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))
    yield kept
    monkeypatch.undo()
    plt.close("all")


def inked(path, *, min_colours=20, min_fraction=0.02):
    a = np.asarray(Image.open(path).convert("RGB"))
    colours = len(np.unique(a.reshape(-1, 3), axis=0))
    fraction = float((a.min(axis=-1) < 240).mean())
    assert colours >= min_colours and fraction >= min_fraction, (path, colours, fraction)


def texts(fig):
    return [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]


def check_text(fig, *, need_um=True):
    labels = [a.get_xlabel() + " " + a.get_ylabel() for a in fig.axes]
    words = " ".join(t.get_text() for t in texts(fig))
    if need_um:
        assert "µm" in " ".join(labels), labels
    assert " um" not in words and "(um" not in words and "um/" not in words, words
    small = [(t.get_text(), t.get_fontsize()) for t in texts(fig) if t.get_fontsize() < 7]
    assert not small, small


def cells_table():
    rng = np.random.default_rng(0)
    rows = []
    for coat in ("PDMS", "PEG"):
        for h in (5.0, 10.0):
            for day in (1, 2, 3):
                for _ in range(4):
                    rows.append(dict(bottom_coating=coat, chamber_height_um=h, chamber_length_um=360.0, day=day,
                                     vx_um_per_s=rng.normal(0.1, 0.02),
                                     area_ratio_bottom_over_top=np.nan if (coat, h) == ("PEG", 10.0)
                                     else rng.normal(1.2, 0.1)))
    return pd.DataFrame(rows)


def conditions_table(cells):
    g = cells.groupby(["chamber_height_um", "bottom_coating", "chamber_length_um"])["vx_um_per_s"]
    return g.agg(mean_vx_um_per_s="mean", sem_vx_um_per_s="sem", n_cells="size").reset_index()


def test_experiment_report_figures(tmp_path, figures):
    from cellwet.report import experiment as E

    cells = cells_table()
    cond = conditions_table(cells)
    E.plot_speed_vs_height(cond, tmp_path / "h.png")
    E.plot_superplot(cells, tmp_path / "s.png")
    E.plot_speed_vs_gradient(cond, tmp_path / "g.png")
    E.plot_area_ratio(cells, tmp_path / "r.png")
    for f in ("h", "s", "g", "r"):
        inked(tmp_path / f"{f}.png")
    h, s, g, r = figures[:4]
    check_text(h)
    check_text(g)
    for fig in (s, r):
        check_text(fig, need_um=False)
        assert "µm" in " ".join(t.get_text() for t in fig.axes[0].get_xticklabels())
    assert "SEM over cells" in h.axes[0].get_legend().get_title().get_text()
    # one gradient: the conditions are spread along x, not stacked at one x
    xs = {round(float(line.get_xdata()[0]), 6) for line in g.axes[0].get_lines() if len(line.get_xdata())}
    assert len(xs) == 4
    # the ratio SuperPlot: cells and day medians as points, n under each condition, the missing one named
    ticks = [t.get_text() for t in r.axes[0].get_xticklabels()]
    assert any("n = 12, 3 d" in t for t in ticks) and any("n = 0" in t for t in ticks)
    assert any("no contact" in t.get_text() for t in texts(r))
    n_points = sum(len(c.get_offsets()) for c in r.axes[0].collections)
    assert n_points >= 3 * 12 + 3 * 3


def test_track_overlay_has_a_scale_bar(tmp_path, figures):
    from cellwet.report.experiment import plot_track_overlay

    rng = np.random.default_rng(1)
    img = tmp_path / "day1_dic.ome.tif"
    write_ome_tiff(img, rng.integers(0, 4000, (2, 60, 200)).astype(np.uint16), axes="TYX", pixel_size_um=0.8,
                   frame_interval_s=15.0)
    tracks = pd.DataFrame({"file": img.name, "segment": [0] * 5, "x": np.linspace(20, 120, 5), "y": 30.0})
    plot_track_overlay(tracks, pd.DataFrame({"kind": ["dic"], "path": [str(img)]}), tmp_path / "qc.png")
    inked(tmp_path / "qc.png")
    words = [t.get_text() for t in texts(figures[0])]
    assert any(w.endswith(" µm") for w in words), words  # the scale bar's label
    check_text(figures[0], need_um=False)


def test_compare_figure(tmp_path, figures):
    from cellwet.report.compare import _compare_into

    cells = cells_table()
    mod = pd.DataFrame(dict(chamber_height_um=[5.0, 10.0, 5.0, 10.0],
                            bottom_coating=["PDMS", "PDMS", "PEG", "PEG"], speed_um_per_s=[0.12, 0.08, 0.11, 0.09],
                            contact_ratio_bottom_over_top=[1.2, 1.1, 1.3, 1.0]))
    _compare_into(tmp_path, cells, mod, tmp_path, tmp_path, plt)
    inked(tmp_path / "compare.png")
    fig = figures[0]
    check_text(fig)
    words = " ".join(t.get_text() for t in texts(fig))
    assert "mean ± SEM over days (n = 3 days" in words
    # no label beside the ratio points (they overlapped): a legend names coating and height instead
    assert not [t for t in fig.axes[2].texts]
    fig.canvas.draw()
    boxes = [t.get_window_extent() for t in texts(fig)]
    overlaps = [(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1:] if a.overlaps(b)]
    assert len(overlaps) <= 2, overlaps  # at most a tick touching a neighbour's at a corner


def test_shape_figure_keeps_arrows_in_the_cell_with_a_key_and_a_colour_bar(tmp_path):
    from cellwet.report.sim_plots import plot_shape
    from cellwet.sim.model import CellModel
    from cellwet.sim.params import PhysicalParams, preset

    model = CellModel(PhysicalParams(adhesion_pN=20.0), preset("draft"))
    state = model.initial_state()
    rng = np.random.default_rng(0)
    state.ux = rng.normal(0, 0.1, state.phi.shape)
    state.uy = rng.normal(0, 0.1, state.phi.shape)
    fig = plot_shape(model, state, "a cell")
    fig.savefig(tmp_path / "shape.png")
    inked(tmp_path / "shape.png")
    check_text(fig)
    assert len(fig.axes) == 2  # the image and its colour bar
    q = next(c for c in fig.axes[0].collections if type(c).__name__ == "Quiver")
    x, y = q.get_offsets().T
    g = model.grid
    phi_at = state.phi[np.round(y / g.ly_um * g.ny - 0.5).astype(int).clip(0, g.ny - 1),
                       np.round(x / g.lx_um * g.nx - 0.5).astype(int).clip(0, g.nx - 1)]
    assert (phi_at > 0.3).all()
    keys = [a for a in fig.axes[0].get_children() if type(a).__name__ == "QuiverKey"]
    assert keys and "µm/min" in keys[0].text.get_text()  # the arrow scale
    plt.close(fig)


def test_paper_figures(tmp_path, figures):
    from cellwet.paper.figures import FIGURES
    from cellwet.paper.reproduce import plot_figure, plot_flow_fields, plot_speed_map, plot_theory_vs_simulation

    outline = [[np.cos(t) * 10, 4 + np.sin(t) * 4] for t in np.linspace(0, np.pi, 20)]
    ab = pd.DataFrame(dict(panel="ab", chamber_height_um=[5.0, 6.0, 8.0], speed_um_per_s=[0.2, 0.15, 0.1],
                           effective_height_um=[3.0, 3.5, 4.0]))
    cd = pd.DataFrame(dict(panel="cd", adhesion_pN=[10.0, 20.0, 30.0], speed_um_per_s=[0.1, 0.15, 0.2],
                           effective_height_um=[4.0, 3.5, 3.0]))
    df = pd.concat([ab, cd], ignore_index=True)
    results = [dict(r, outline_um=outline) for r in df.to_dict("records")]
    plot_figure(FIGURES["fig3"], df, results, tmp_path / "fig3.png")
    inked(tmp_path / "fig3.png")
    fig = figures[-1]
    check_text(fig)
    xlabels = [a.get_xlabel() for a in fig.axes]
    # a, b: the height sweep; c, d: the adhesion sweep; each on its own axes
    assert xlabels[:4] == ["chamber height (µm)"] * 2 + ["adhesion $A$ (pN)"] * 2
    assert [a.get_title(loc="left")[:1] for a in fig.axes] == list("abcde")
    plot_speed_map(pd.DataFrame(dict(adhesion_pN=[10.0, 10, 20, 20], friction_Pa_s_per_um=[1.0, 10, 1, 10],
                                     speed_um_per_s=[0.1, 0.2, 0.15, 0.3])), tmp_path / "map.png")
    inked(tmp_path / "map.png")
    check_text(figures[-1])
    assert "$\\xi_s$" in figures[-1].axes[0].get_xlabel()
    x, y = np.linspace(0, 30, 31), np.linspace(0, 10, 11)
    X, Y = np.meshgrid(x, y)
    phi = ((X - 15) ** 2 / 100 + (Y - 3) ** 2 / 16 < 1).astype(float)
    ff = dict(x_um=x, y_um=y, phi=phi, substrate=(Y < 1).astype(float), ux_cell_frame_um_per_s=0.1 * phi,
              uy_um_per_s=0.05 * phi)
    plot_flow_fields([dict(case="one", speed_um_per_s=0.1, flow_field=ff)], tmp_path / "flow.png",
                     label_keys=["case"])
    inked(tmp_path / "flow.png")
    check_text(figures[-1])
    th = pd.DataFrame(dict(figure=["fig2", "fig2", "fig3ab"], predicted_speed_um_per_s=[0.1, 0.2, 0.15],
                           speed_um_per_s=[0.11, 0.19, 0.14]))
    plot_theory_vs_simulation(th, tmp_path / "theory.png")
    inked(tmp_path / "theory.png", min_fraction=0.01)
    check_text(figures[-1], need_um=False)
    assert "H_\\mathrm{eff}" in figures[-1].axes[0].get_xlabel()


def test_branch_figures_mark_stability_and_unconfirmed_verdicts(tmp_path, figures):
    from cellwet.paper.branches import COLUMNS
    from cellwet.report.branch_plots import plot_branches, plot_modes

    rows = []
    for branch, hs in (("symmetric", (4.0, 5.0, 6.0, 7.0)), ("lopsided", (5.0, 6.0))):
        for h in hs:
            rows.append({c: np.nan for c in COLUMNS} | dict(
                reading="unit", branch=branch, h_um=h, speed_um_per_s=0.1 / h, effective_height_um=0.9 * h,
                contact_ratio_bottom_over_top=1.0 if branch == "symmetric" else 0.8,
                stable=branch == "lopsided" or h in (4.0, 7.0), verified=None if h == 5.0 else h != 6.0))
    df = pd.DataFrame(rows, columns=COLUMNS)
    bif = pd.DataFrame([{"reading": "unit", "kind": "pitchfork", "h_um": 4.6, "h_low_um": 4.5, "h_high_um": 4.7}])
    plot_branches(df, tmp_path / "b.png", bifurcations=bif)
    inked(tmp_path / "b.png", min_colours=10, min_fraction=0.01)
    fig = figures[-1]
    check_text(fig)
    ax = fig.axes[0]
    styles = {ln.get_linestyle() for ln in ax.get_lines()}
    assert {"-", "--"} <= styles  # stable and unstable segments both drawn
    assert any(ln.get_marker() == "x" for ln in ax.get_lines())  # h = 6 not confirmed on the map
    assert any(ln.get_linestyle() == ":" and np.allclose(ln.get_xdata(), 4.6) for ln in ax.get_lines())
    assert "pitchfork" in [t.get_text() for t in ax.texts]
    plot_modes({"unit_symmetric_h8.00": np.outer(np.linspace(-1, 1, 16), np.ones(32))}, tmp_path / "m.png")
    inked(tmp_path / "m.png", min_colours=10, min_fraction=0.01)
