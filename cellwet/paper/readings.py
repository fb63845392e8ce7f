"""Readings of the paper as data: named sets of overrides, each reproduced, side by side.

Where the paper is ambiguous (the unit of eta_a, how a chamber's two protrusion bands combine,
the chamber's starting shape), each defensible reading is a named set of ``--set`` overrides in a
TOML file (the shipped one: ``cellwet/paper/readings.toml``)::

    [unit]
    description = "eta_a = 10^3 pN um^2 / eps^2 = 250 pN; the two bands summed"
    sets = { protrusion_coefficient = 250.0, band_rule = "sum" }

``cellwet reproduce FIGURE...|all --matrix FILE.toml --out DIR`` runs every reading's figures in
one sweep over one run cache (``DIR/cache``: a run that two readings share, such as a one-substrate
run under two band rules, runs once), writes each reading's figures and claims under
``DIR/readings/NAME/`` as ``cellwet reproduce --set`` would, and the claim x reading matrix as
``claims_matrix.csv`` (one row per claim, one column per reading: ``holds`` / ``fails``),
``claims_by_reading.csv`` (one row per claim and reading, with the evidence), ``claims_matrix.md``
and ``claims_matrix.png``. Each reading's folder records what cellwet wrote there
(``.cellwet-out.json``); a rerun with another matrix file removes the folders of readings that file
does not have when they hold only what cellwet wrote there, and refuses to run beside any other.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.outputs import (IGNORABLE, MARKER, atomic_write_text, cellwet_record, markdown_table, prepare_out_dir,
                             provenance, refuse_entries_of_another_kind, releases_out_dirs, save_figure, write_csv,
                             write_json)
from cellwet.paper.reproduce import _check_names, figure_files, figure_specs, steadiness_note, write_figures
from cellwet.sim.scene import NUMERIC_KEYS, PARAM_KEYS, build_scene
from cellwet.sim.sweep import require_scheduler_support, run_sweep

BUILTIN = "builtin"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
MATRIX_ID_COLUMNS = ["figure", "id", "claim"]
MATRIX_FILES = ["claims_matrix.csv", "claims_by_reading.csv", "claims_matrix.md", "claims_matrix.png", "run.json"]


def builtin_readings_path() -> Path:
    """The shipped readings file (``cellwet/paper/readings.toml``)."""
    return Path(str(resources.files("cellwet.paper") / "readings.toml"))


def read_readings(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read and validate a readings file: ``{name: {"description": str, "sets": {key: value}}}``
    in the file's order. ``path`` = ``"builtin"`` reads the shipped file.

    Every key is checked: a reading is a TOML table with ``sets`` (a table of physical or numerical
    keys, as ``--set`` takes them) and an optional ``description``; each reading's overrides must
    build a one-substrate and a chamber scene. Errors name the file, the reading and the key."""
    p = builtin_readings_path() if str(path) == BUILTIN else Path(path)
    try:
        table = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CellwetError(f"--matrix {p}: no such file (a TOML file of readings, or 'builtin')") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CellwetError(f"--matrix {p}: cannot read it ({exc})") from None
    except (tomllib.TOMLDecodeError, RecursionError) as exc:  # RecursionError: nested too deeply
        raise CellwetError(f"--matrix {p}: not valid TOML ({exc})") from None
    if not table:
        raise CellwetError(f"--matrix {p}: no readings (expected one [NAME] table per reading)")
    out: dict[str, dict[str, Any]] = {}
    for name, r in table.items():
        where = f"--matrix {p}: reading {name!r}"
        if not _NAME.match(name):
            raise CellwetError(f"{where}: a reading's name must be letters, digits, '_', '-' or '.' "
                               "(it names a folder)")
        if not isinstance(r, dict):
            raise CellwetError(f"{where}: expected a table with sets = {{...}}, got {r!r}")
        unknown = sorted(set(r) - {"description", "sets"})
        if unknown:
            raise CellwetError(f"{where}: unknown key {unknown[0]!r} (expected description, sets)")
        desc = r.get("description", "")
        if not isinstance(desc, str):
            raise CellwetError(f"{where}: description = {desc!r}; expected a string")
        sets = r.get("sets", {})
        if not isinstance(sets, dict):
            raise CellwetError(f"{where}: sets = {sets!r}; expected a table of KEY = VALUE")
        for k, v in sets.items():
            if k not in PARAM_KEYS and k not in NUMERIC_KEYS:
                raise CellwetError(f"{where}: sets.{k}: unknown key (a physical or numerical key, as --set takes)")
            if isinstance(v, (dict, list)):
                raise CellwetError(f"{where}: sets.{k} = {v!r}; expected a single value")
        for scene in ("single_substrate", "chamber"):
            try:
                build_scene(scene, preset_name="draft", sets=sets)
            except CellwetError as exc:
                raise CellwetError(f"{where}: {exc}") from None
        out[name] = {"description": desc, "sets": dict(sets)}
    return out


def write_readings(readings: dict[str, dict[str, Any]], path: str | Path) -> Path:
    """Write readings (as :func:`read_readings` returns them) as a readings file that reads back
    to the same readings, atomically; returns the path."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            if not math.isfinite(v):
                raise CellwetError(f"write_readings: {v!r} has no TOML form here; expected a finite number")
            return repr(v)
        return json.dumps(str(v))  # a TOML basic string: JSON's escapes are TOML's

    lines = ["# readings written by cellwet (docs/paper-figures.md, \"Readings\")"]
    for name, r in readings.items():
        if not _NAME.match(name):
            raise CellwetError(f"write_readings: reading {name!r}: letters, digits, '_', '-' or '.' only")
        sets = ", ".join(f"{k} = {value(v)}" for k, v in r.get("sets", {}).items())
        lines += ["", f"[{name}]", f"description = {json.dumps(str(r.get('description', '')))}",
                  f"sets = {{ {sets} }}"]
    atomic_write_text(Path(path), "\n".join(lines) + "\n")
    return Path(path)


def claims_matrix(claims_by_reading: dict[str, list[dict]]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The claim x reading table (wide: ``figure, id, claim`` and one column per reading holding
    ``holds`` or ``fails``) and the long table (``reading, figure, id, claim, holds, evidence``).

    Rows are the paper's claims. Under a reading where some run of a figure stopped (a cell that
    split, a blow-up), :func:`cellwet.paper.reproduce.reproduce` reports one ``<figure>-runs``
    claim instead of the figure's own; here each of the figure's claims then reads ``fails``, with
    that claim's evidence (which runs stopped and why): the reading does not support it."""
    every = [c for claims in claims_by_reading.values() for c in claims]
    evaluated = {c["figure"] for c in every if not c["id"].endswith("-runs")}
    # a figure evaluated under no reading keeps its "<figure>-runs" row, so it does not vanish
    rows_of = [c for c in every if not c["id"].endswith("-runs") or c["figure"] not in evaluated]
    ids = pd.DataFrame([{"figure": c["figure"], "id": c["id"], "claim": c["claim"]} for c in rows_of],
                       columns=MATRIX_ID_COLUMNS).drop_duplicates("id").reset_index(drop=True)
    rows = []
    for name, claims in claims_by_reading.items():
        by_id = {c["id"]: c for c in claims}
        for _, r in ids.iterrows():
            c = by_id.get(r["id"])
            if c is None:
                stopped = by_id.get(f"{r['figure']}-runs")
                evidence = (f"not evaluated: {stopped['evidence']}" if stopped is not None
                            else "not evaluated: the figure was not reproduced under this reading")
                rows.append({"reading": name, **r.to_dict(), "holds": False, "evidence": evidence})
            else:
                rows.append({"reading": name, **r.to_dict(), "holds": bool(c["holds"]),
                             "evidence": str(c["evidence"]) + steadiness_note(c)})
    long = pd.DataFrame(rows, columns=["reading"] + MATRIX_ID_COLUMNS + ["holds", "evidence"])
    wide = ids.copy()
    for name in claims_by_reading:
        h = long[long.reading == name].set_index("id")["holds"]
        wide[name] = ["holds" if h[i] else "fails" for i in ids["id"]]
    return wide, long


def matrix_markdown(wide: pd.DataFrame, long: pd.DataFrame, readings: dict[str, dict], *, preset: str) -> str:
    names = list(readings)
    lines = [f"# Paper claims under each reading, preset `{preset}`", ""]
    lines.append(markdown_table(pd.DataFrame([{"reading": n, "sets": ", ".join(
        f"{k} = {v}" for k, v in readings[n]["sets"].items()) or "(defaults)",
        "holds": int((wide[n] == "holds").sum()), "of": len(wide), "description": readings[n]["description"]}
        for n in names]), {"reading": "{reading}", "overrides": "{sets}", "claims that hold": "{holds} of {of}",
                           "description": "{description}"}))
    lines += ["", "## Claim x reading", ""]
    cols = {"figure": "{figure}", "claim": "{id}"}
    cols.update({n: "{" + n + "}" for n in names})
    lines.append(markdown_table(wide, cols))
    lines += ["", "## Evidence", ""]
    for n in names:
        lines += [f"### {n}", ""]
        lines.append(markdown_table(long[long.reading == n].assign(
            result=lambda d: np.where(d.holds, "holds", "**fails**")),
            {"claim": "{id}", "result": "{result}", "evidence": "{evidence}"}))
        lines.append("")
    return "\n".join(lines) + "\n"


def plot_matrix(wide: pd.DataFrame, path: Path) -> None:
    names = [c for c in wide.columns if c not in MATRIX_ID_COLUMNS]
    m = np.array([[1.0 if v == "holds" else 0.0 for v in wide[n]] for n in names]).T
    f, ax = plt.subplots(figsize=(1.9 + 1.1 * len(names), 1.2 + 0.28 * len(wide)))
    ax.imshow(m, cmap=plt.matplotlib.colors.ListedColormap(["#d95f02", "#1b9e77"]), vmin=0, vmax=1,
              aspect="auto")
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            ax.text(j, i, "holds" if m[i, j] else "fails", ha="center", va="center", fontsize=7, color="w")
    ax.set_xticks(range(len(names)), [f"{n}\n{int(m[:, j].sum())}/{len(wide)}" for j, n in enumerate(names)],
                  fontsize=8, rotation=30, ha="right")
    ax.set_yticks(range(len(wide)), wide["id"].tolist(), fontsize=7)
    ax.set_title("the paper's claims under each reading (count: claims that hold)", fontsize=9)
    f.tight_layout()
    save_figure(f, path, dpi=120)
    plt.close(f)


MATRIX_COMMAND = "reproduce --matrix"


def _reading_record(folder: Path) -> dict | None:
    """The record (:data:`~cellwet.outputs.MARKER`) that ``reproduce --matrix`` writes in a
    reading's folder, where it is one: a plain file, written by cellwet (its version), by this
    command, for the reading the folder is named after; else None."""
    f = folder / MARKER
    record = None if f.is_symlink() or not f.is_file() else cellwet_record(f)
    if record is None or not (record.get("command") == MATRIX_COMMAND and record.get("reading") == folder.name
                              and isinstance(record.get("files"), list)):
        return None
    return record


def _listed_files(folder: Path) -> list[str]:
    """The files a reading's folder records as cellwet's (:func:`_reading_record`) that are still
    there as plain files; none where there is no such record."""
    record = _reading_record(folder)
    if record is None:
        return []
    return [f for f in record["files"] if isinstance(f, str) and f and Path(f).name == f
            and not (folder / f).is_symlink() and (folder / f).is_file()]


def _holds_only_what_cellwet_wrote(folder: Path) -> bool:
    """True where ``folder`` (not a link) is a reading's folder of ``reproduce --matrix`` and every
    entry beside its record is a plain file (no folder, no link) that the record lists."""
    if folder.is_symlink() or not folder.is_dir():
        return False
    listed = set(_listed_files(folder))
    if not listed:
        return False
    return all(e.name == MARKER or e.name in listed for e in folder.iterdir())


def _stale_readings(outp: Path, readings: dict, src: Path) -> list[Path]:
    """The folders under ``outp/readings/`` of readings that are not in ``readings`` (an earlier
    run's, with another matrix file), each holding only what cellwet wrote there
    (:func:`_holds_only_what_cellwet_wrote`). Anything else there is refused (one line naming it):
    the readings folder describes the current matrix alone, and what cellwet did not write is never
    removed."""
    top = outp / "readings"
    if not top.is_dir():
        return []
    stale = []
    for e in sorted(top.iterdir()):
        if e.name in readings or e.name in IGNORABLE:
            continue
        if not _holds_only_what_cellwet_wrote(e):
            raise CellwetError(f"output {e}: not a reading of --matrix {src}, and not a reading folder holding "
                               "only what cellwet wrote there; move it away, or choose another --out")
        stale.append(e)
    return stale


@releases_out_dirs
def reproduce_matrix(names: list[str], *, matrix: str | Path, out: str | Path, preset: str = "standard",
                     jobs: int = 1, force: bool = False, resume: bool = True, scheduler=None,
                     continuation: bool = False) -> dict:
    """Reproduce the figures ``names`` under every reading of the file ``matrix`` (one sweep, one
    run cache; ``continuation`` as in :func:`cellwet.paper.reproduce.reproduce`), write each
    reading's outputs under ``out/readings/NAME/`` and the matrix files.
    The folders an earlier run left there for readings the file does not have are removed once the
    outputs are written (:func:`_stale_readings`; refused before any run where one holds what
    cellwet did not write). Returns ``{"readings": ..., "matrix": wide DataFrame, "claims": {name:
    claims}, "removed_readings": [names], ...}``."""
    names = _check_names(names)
    readings = read_readings(matrix)
    if continuation and scheduler is not None:  # before any folder is made
        raise CellwetError("--continuation with --scheduler: continuation runs on local processes only; drop one")
    if scheduler is not None:
        require_scheduler_support(scheduler)
    src = builtin_readings_path() if str(matrix) == BUILTIN else Path(matrix)
    specs = {r: figure_specs(names, preset, readings[r]["sets"], where=f"--matrix {src}: reading {r!r}: sets")
             for r in readings}
    outp = prepare_out_dir(out, force=force, resume=resume)
    refuse_entries_of_another_kind(
        outp, folders=["cache", "readings", *(f"readings/{r}" for r in readings)],
        files=[*MATRIX_FILES, *(f"readings/{r}/{f}" for r in readings for f in [*figure_files(names), MARKER])])
    stale = _stale_readings(outp, readings, src)
    every = [s for r in readings for n in names for s in specs[r][n]]
    flat = run_sweep(every, outp / "cache", jobs=jobs, scheduler=scheduler, continuation=continuation)
    claims: dict[str, list[dict]] = {}
    at = 0
    for r in readings:
        n_runs = sum(len(specs[r][n]) for n in names)
        sub = outp / "readings" / r
        sub.mkdir(parents=True, exist_ok=True)
        written: list[str] = []
        claims[r] = write_figures(sub, names, specs[r], flat[at:at + n_runs], preset=preset,
                                  sets=readings[r]["sets"], written=written, continuation=continuation)
        # the record of what cellwet wrote here (an earlier run's files too): what a later rerun
        # with another matrix file may remove
        write_json(sub / MARKER, {"command": MATRIX_COMMAND, "reading": r,
                                  "files": sorted({*written, *_listed_files(sub)}), **provenance()})
        at += n_runs
    wide, long = claims_matrix(claims)
    write_csv(outp / "claims_matrix.csv", wide)
    write_csv(outp / "claims_by_reading.csv", long)
    atomic_write_text(outp / "claims_matrix.md", matrix_markdown(wide, long, readings, preset=preset))
    plot_matrix(wide, outp / "claims_matrix.png")
    write_json(outp / "run.json", provenance(command="reproduce --matrix", figures=names, preset=preset,
                                             matrix_file=str(src), readings=readings,
                                             scheduler=None if scheduler is None else str(scheduler),
                                             continuation=continuation))
    removed, kept = [], []
    for e in stale:
        # checked again: the sweep can take hours, and a file added meanwhile is the user's
        if not _holds_only_what_cellwet_wrote(e):
            kept.append(e.name)
            continue
        try:
            shutil.rmtree(e)
        except OSError as exc:
            raise CellwetError(f"output {e}: cannot remove this earlier matrix's reading folder "
                               f"({exc.strerror})") from None
        removed.append(e.name)
    return {"readings": readings, "matrix": wide, "claims": claims, "runs": len(flat),
            "distinct_runs": len({s.key() for s in every}), "removed_readings": removed, "kept_readings": kept}
