"""What every cellwet figure shares: units typeset (µm, µm/min, mathtext symbols), fonts of at least
7 pt at the saved size (figures are drawn at their print size, one or two journal columns wide), and
a scale bar for images."""

from __future__ import annotations

import contextlib

import matplotlib.pyplot as plt

UM = "µm"
UM_PER_MIN = "µm/min"
UM_PER_S = "µm/s"
VX = r"$V_x$"
HEFF = r"$H_\mathrm{eff}$"
XI_S = r"$\xi_s$"
# print widths (inches): one and two columns of a journal page
ONE_COLUMN_IN = 3.4
TWO_COLUMN_IN = 7.0
MIN_FONT_PT = 7.0
# fonts at the print size: none under MIN_FONT_PT
RC = {"font.size": 8, "axes.labelsize": 8, "axes.titlesize": 8, "xtick.labelsize": 7, "ytick.labelsize": 7,
      "legend.fontsize": 7, "legend.title_fontsize": 7, "figure.titlesize": 9, "lines.markersize": 4,
      "axes.linewidth": 0.6, "lines.linewidth": 1.0, "errorbar.capsize": 2, "savefig.dpi": 300}


@contextlib.contextmanager
def paper_style():
    """Within the block, figures are drawn with :data:`RC` (fonts >= 7 pt)."""
    with plt.rc_context(RC):
        yield


def nice_length(target: float) -> float:
    """A round length (1, 2 or 5 x 10^k) at most ``target``."""
    import math

    if not target > 0:
        return 0.0
    k = 10 ** math.floor(math.log10(target))
    return max(m * k for m in (1, 2, 5) if m * k <= target)


def scale_bar(ax, *, length_um: float, pixels_per_um: float = 1.0, label: str | None = None,
              color: str = "w", loc: str = "lower right") -> None:
    """A scale bar of ``length_um`` on an image axis whose data unit is ``1 / pixels_per_um`` µm
    (pixels: ``pixels_per_um = 1 / pixel size``; an axis in µm: 1), labelled ``"<length> µm"``."""
    from matplotlib.font_manager import FontProperties
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    y0, y1 = ax.get_ylim()
    bar = AnchoredSizeBar(ax.transData, length_um * pixels_per_um, label or f"{length_um:g} {UM}", loc,
                          pad=0.4, borderpad=0.3, sep=2, color=color, frameon=False,
                          size_vertical=0.012 * abs(y1 - y0),
                          fontproperties=FontProperties(size=MIN_FONT_PT + 1))
    ax.add_artist(bar)
