"""The analysis configuration file of ``cellwet analyze --config FILE.toml``: per kind of
time-lapse in the manifest (``dic``, ``phase``, ``fluorescence``) the modality, segmenter, cell
diameter, linking, the paper's filters and the velocity lag.

Layout (every key optional; a missing one takes :class:`~cellwet.analysis.pipeline.TrackSettings`'s
default, the paper's protocol)::

    [dic]
    modality = "dic"                 # dic | phase | fluorescence
    segmenter = "classical"          # a model folder of `cellwet train-segmenter` (relative to this file),
                                     # or "cellpose" with cellpose_model = "weights file"
    cell_diameter_um = 10.0
    dic_method = "reconstruct"       # modality dic: reconstruct (integrate the shear relief) | texture
    shear_angle_deg = 45.0           # modality dic, reconstruct: the microscope's shear direction
                                     # (degrees from the image's +x axis towards +y, the row index)
    lag_s = 45.0
    [dic.linking]
    linker = "trackpy"               # trackpy | laptrack
    search_range_um = 8.0            # the furthest a cell moves between frames
    memory_frames = 2                # frames a cell may be missed and still linked
    [dic.filters]
    encounter_distance_um = 12.0     # track pieces nearer another cell than this are cut
    min_frames = 5                   # keep pieces longer than this many frames
    end_margin_um = 30.0             # exclude positions this near a chamber end

An unknown table or key is refused in one line naming the file and the key (a typo must not fall
back silently to a default).
"""

from __future__ import annotations

import tomllib
from dataclasses import replace
from pathlib import Path

from cellwet import CellwetError
from cellwet.analysis.pipeline import CELLPOSE, TRACKED_KINDS, TrackSettings
from cellwet.analysis.provenance import sha256_file
from cellwet.analysis.segment import dic_option_conflict

# config key -> TrackSettings field, per table ("" = the kind's own table)
KEYS = {
    "": {"modality": "modality", "segmenter": "segmenter", "cell_diameter_um": "cell_diameter_um",
         "lag_s": "lag_s", "cellpose_model": "cellpose_model", "dic_method": "dic_method",
         "shear_angle_deg": "shear_angle_deg"},
    "linking": {"linker": "linker", "search_range_um": "max_step_um", "memory_frames": "gap_frames"},
    "filters": {"encounter_distance_um": "encounter_distance_um", "min_frames": "min_frames",
                "end_margin_um": "end_margin_um"},
}
_STRINGS = {"modality", "segmenter", "linker", "cellpose_model", "dic_method"}
_INTEGERS = {"memory_frames", "min_frames"}


def default_settings(kind: str) -> TrackSettings:
    """The paper's protocol for a kind of time-lapse: its modality, every other setting the default."""
    return TrackSettings(modality=kind)


def read_config(path: str | Path) -> dict:
    """Read and check an analysis configuration.

    Returns ``dict(path=..., sha256=..., kinds={kind: TrackSettings})`` for the kinds the file
    configures. Refused in one line naming the file and key: a file that is not TOML, an unknown
    kind, table or key, a value of the wrong type or out of range, a segmenter folder that does not
    exist."""
    path = Path(path)
    if not path.is_file():
        raise CellwetError(f"--config {path}: file not found (expected a .toml analysis configuration)")
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise CellwetError(f"{path}: not a valid TOML file ({' '.join(str(exc).split())})") from None
    except OSError as exc:
        raise CellwetError(f"--config {path}: cannot read it ({exc.strerror or exc})") from None
    kinds = {}
    for kind, table in doc.items():
        if kind not in TRACKED_KINDS:
            raise CellwetError(f"{path}: unknown key {kind!r}; expected tables named after the "
                               f"manifest's time-lapse kinds: {', '.join(TRACKED_KINDS)}")
        if not isinstance(table, dict):
            raise CellwetError(f"{path}: {kind} must be a table ([{kind}]), got {table!r}")
        kinds[kind] = _kind_settings(path, kind, table)
    return dict(path=str(path.resolve()), sha256=sha256_file(path), kinds=kinds)


def _kind_settings(path: Path, kind: str, table: dict) -> TrackSettings:
    values = {}
    for key, v in table.items():
        if key in KEYS and key:
            if not isinstance(v, dict):
                raise CellwetError(f"{path}: {kind}.{key} must be a table ([{kind}.{key}]), got {v!r}")
            for k2, v2 in v.items():
                if k2 not in KEYS[key]:
                    raise CellwetError(f"{path}: unknown key {kind}.{key}.{k2}; expected one of "
                                       f"{', '.join(KEYS[key])}")
                values[KEYS[key][k2]] = _checked(path, f"{kind}.{key}.{k2}", k2, v2)
        elif key in KEYS[""]:
            values[KEYS[""][key]] = _checked(path, f"{kind}.{key}", key, v)
        else:
            raise CellwetError(f"{path}: unknown key {kind}.{key}; expected one of "
                               f"{', '.join(list(KEYS['']) + ['linking', 'filters'])}")
    seg = values.get("segmenter")
    modality = values.get("modality", default_settings(kind).modality)
    conflict = dic_option_conflict(values, modality=modality, segmenter=seg, dic_method=values.get("dic_method"))
    if conflict is not None:
        k, why = conflict
        raise CellwetError(f"{path}: {kind}.{k} is " + {
            "modality": f"an option of modality 'dic', not {modality!r}",
            "segmenter": f"an option of the classical segmenter, not of segmenter = {seg!r}",
            "texture": "an option of dic_method = 'reconstruct' (texture has no shear angle)"}[why])
    if values.get("cellpose_model") is not None:
        cp = Path(values["cellpose_model"])
        values["cellpose_model"] = str(cp if cp.is_absolute() else (path.parent / cp).resolve())
        if seg != CELLPOSE:
            raise CellwetError(f"{path}: {kind}.cellpose_model is only for {kind}.segmenter = 'cellpose'")
    if seg == CELLPOSE:
        if values.get("cellpose_model") is None:
            raise CellwetError(f"{path}: {kind}.segmenter = 'cellpose' needs {kind}.cellpose_model, the "
                               "path of a Cellpose weights file")
    elif seg is not None and seg != "classical":
        p = Path(seg) if Path(seg).is_absolute() else (path.parent / seg).resolve()
        if not p.is_dir():
            raise CellwetError(f"{path}: {kind}.segmenter = {seg!r}: no such model folder ({p}); expected "
                               "'classical' or a folder written by cellwet train-segmenter")
        values["segmenter"] = str(p)
    try:
        return replace(default_settings(kind), **values)
    except CellwetError as e:
        raise CellwetError(f"{path}: [{kind}] {e}") from None


def _checked(path: Path, name: str, key: str, v):
    if key in _STRINGS:
        if not isinstance(v, str) or not v.strip():
            raise CellwetError(f"{path}: {name} = {v!r}; expected a non-empty string")
        return v.strip()
    if key in _INTEGERS:
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise CellwetError(f"{path}: {name} = {v!r}; expected an integer >= 0")
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise CellwetError(f"{path}: {name} = {v!r}; expected a number")
    return float(v)
