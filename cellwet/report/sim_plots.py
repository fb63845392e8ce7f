"""Pictures of a simulated cell."""

from __future__ import annotations

from typing import TYPE_CHECKING

import matplotlib.pyplot as plt

if TYPE_CHECKING:
    from cellwet.sim.model import CellModel, State


def plot_shape(model: CellModel, state: State, title: str = ""):
    """The cell (phi colour map with its colour bar, phi = 1/2 outline, the substrate face dashed)
    with the flow phi*u as arrows inside the cell (phi > 1/2), the longest arrow one arrow spacing
    long, and an arrow-scale key in µm/min; to scale."""
    import numpy as np

    from cellwet.report.style import TWO_COLUMN_IN, UM, UM_PER_MIN, paper_style

    g, geo = model.grid, model.geometry_of(state)
    with paper_style():
        w = TWO_COLUMN_IN
        fig, ax = plt.subplots(figsize=(w, min(w, w * g.ly_um / g.lx_um + 1.0)))
        ext = (0, g.lx_um, 0, g.ly_um)
        im = ax.imshow(state.phi, origin="lower", extent=ext, cmap="viridis", vmin=0, vmax=1)
        ax.contour(g.X, g.Y, state.phi, levels=[0.5], colors="k", linewidths=1.0)
        ax.contour(g.X, g.Y, geo.chi, levels=[0.5], colors="w", linewidths=0.8, linestyles="--")
        step = max(1, g.nx // 32)
        sl = (slice(None, None, step), slice(None, None, step))
        inside = state.phi[sl] > 0.5
        ux, uy = 60 * (state.phi * state.ux)[sl], 60 * (state.phi * state.uy)[sl]  # um/min
        spacing = step * g.lx_um / g.nx
        vmax = float(np.hypot(ux[inside], uy[inside]).max()) if inside.any() else 0.0
        if vmax > 0:
            # the longest arrow spans one arrow spacing: arrows stay inside the cell
            q = ax.quiver(g.X[sl][inside], g.Y[sl][inside], ux[inside], uy[inside], color="r",
                          scale_units="xy", angles="xy", scale=vmax / spacing, width=0.003)
            key = float(f"{vmax:.1g}")
            ax.quiverkey(q, 0.80, 1.03, key, f"{key:g} {UM_PER_MIN}", labelpos="E", coordinates="axes",
                         fontproperties={"size": 7})
        ax.set_xlabel(f"x ({UM}, co-moving box)")
        ax.set_ylabel(f"y ({UM})")
        ax.set_aspect("equal")
        ax.set_title(title, loc="left")
        fig.colorbar(im, ax=ax, label=r"phase field $\phi$", shrink=0.8, pad=0.02)
        fig.tight_layout()
    return fig
