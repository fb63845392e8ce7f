"""The 2D check of the rectangle theory as files: ``cellwet theory check --out DIR``
(docs/theory.md, "The 2D check")."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from cellwet.outputs import OutDir, provenance, write_csv, write_json
from cellwet.paper.check2d import check_table
from cellwet.report.theory_plots import plot_check


def theory_check(out: str | Path, *, dx_um: float = 0.25, force: bool = False) -> pd.DataFrame:
    """Run :func:`cellwet.paper.check2d.check_table` at grid spacing ``dx_um`` and write
    ``theory_check.csv``, ``theory_check.png`` and ``run.json`` to ``out`` (refused if not empty
    unless ``force``); return the table."""
    with OutDir(out, force=force, command="theory check") as outp:
        df = check_table(dx_um=dx_um)
        write_csv(outp / "theory_check.csv", df)
        plot_check(df, outp / "theory_check.png")
        write_json(outp / "run.json", provenance(command="theory check", dx_um=dx_um))
    return df
