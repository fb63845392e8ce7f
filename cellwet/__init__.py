"""cellwet: phase-field model of crawling cells and analysis of confined-migration experiments.

Reproduces and extends Cao, Karmakar et al., "Cell Motility Dependence on Adhesive Wetting"
(Soft Matter 15, 2043, 2019).
"""

__version__ = "0.1.0"


class CellwetError(Exception):
    """A user-facing error: bad input, bad parameter, or a run that went wrong.

    The message is one line naming the file or parameter and what was expected; the CLI prints
    it and exits non-zero.
    """
