"""Pictures of a simulated cell."""

from __future__ import annotations

from typing import TYPE_CHECKING

import matplotlib.pyplot as plt

if TYPE_CHECKING:
    from cellwet.sim.model import CellModel, State


def plot_shape(model: CellModel, state: State, title: str = ""):
    """The cell (phi colour map, phi = 1/2 outline) with the flow phi*u as arrows, to scale."""
    g, geo = model.grid, model.geometry_of(state)
    fig, ax = plt.subplots(figsize=(8, 8 * g.ly_um / g.lx_um + 1.0))
    ext = (0, g.lx_um, 0, g.ly_um)
    ax.imshow(state.phi, origin="lower", extent=ext, cmap="viridis", vmin=0, vmax=1)
    ax.contour(g.X, g.Y, state.phi, levels=[0.5], colors="k", linewidths=1.2)
    ax.contour(g.X, g.Y, geo.chi, levels=[0.5], colors="w", linewidths=1.0, linestyles="--")
    step = max(1, g.nx // 32)
    sl = (slice(None, None, step), slice(None, None, step))
    ax.quiver(g.X[sl], g.Y[sl], (state.phi * state.ux)[sl], (state.phi * state.uy)[sl],
              color="r", scale_units="xy", angles="xy")
    ax.set_xlabel("x (um, co-moving box)")
    ax.set_ylabel("y (um)")
    ax.set_aspect("equal")
    ax.set_title(title)
    fig.tight_layout()
    return fig
