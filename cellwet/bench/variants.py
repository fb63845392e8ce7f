"""The simulator benchmark's cases as data: read and check ``variants.toml``.

The file (shipped with the package, ``cellwet/bench/variants.toml``) holds the two bench scenes,
the steady-state variants of ``cellwet bench --suite placement|rows``, the default list of the
rows study and the window cases of ``cellwet bench --suite sim``. Every key is checked on reading:
an unknown key, a wrong type, an unknown preset, scene or variant raises
:class:`~cellwet.CellwetError` naming the file and the key.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from cellwet import CellwetError
from cellwet.sim.params import PRESETS
from cellwet.sim.scene import NUMERIC_KEYS, PARAM_KEYS, builtin_scene_names

SET_KEYS = PARAM_KEYS | NUMERIC_KEYS

_SCENE_KEYS = {"scene": str, "sets": dict, "paper_box": dict}
_VARIANT_KEYS = {"preset": str, "sets": dict}
_WINDOW_KEYS = {"label": str, "preset": str, "group": str, "scenes": list, "full": bool, "fft": str,
                "sets": dict, "grid": dict, "paper_box": bool, "variant": str, "face_shift_rows": int}
_GRID_KEYS = {"nx": int, "dt_s": float}
FFTS = ("scipy", "numpy")


@dataclass(frozen=True)
class WindowCase:
    """One row of ``[[window]]``, as written (expanded per scene by ``bench_cases``)."""

    label: str
    preset: str = "standard"
    group: str = "variant"
    scenes: tuple[str, ...] = ("single",)
    full: bool = False
    fft: str = "scipy"
    sets: dict = field(default_factory=dict)
    grid: dict | None = None
    paper_box: bool = False
    variant: str | None = None
    face_shift_rows: int = 0


@dataclass(frozen=True)
class BenchVariants:
    """The contents of a variants file: ``scenes`` (label -> (scene, sets)), ``paper_boxes``
    (label -> the paper case's box), ``placement`` (label -> (preset, sets)), ``rows_study`` and
    ``window``."""

    source: str
    scenes: dict[str, tuple[str, dict]]
    paper_boxes: dict[str, dict]
    placement: dict[str, tuple[str, dict]]
    rows_study: tuple[str, ...]
    window: tuple[WindowCase, ...]


def _check_table(table, where: str, allowed: dict[str, type], source: str) -> dict:
    if not isinstance(table, dict):
        raise CellwetError(f"{source}: {where} = {table!r}; expected a table")
    for key, value in table.items():
        if key not in allowed:
            raise CellwetError(f"{source}: unknown key {where}.{key}; expected one of "
                               f"{', '.join(sorted(allowed))}")
        want = allowed[key]
        if isinstance(value, bool):
            ok = want is bool
        else:
            ok = isinstance(value, want) or (want is float and isinstance(value, int))
        if not ok:
            raise CellwetError(f"{source}: {where}.{key} = {value!r}; expected a {want.__name__}")
    return table


def _check_sets(sets: dict, where: str, source: str) -> dict:
    for key, value in sets.items():
        if key not in SET_KEYS:
            raise CellwetError(f"{source}: unknown key {where}.sets.{key}; expected a physical or "
                               "numerical key (docs/parameters.md)")
        if isinstance(value, (dict, list)):
            raise CellwetError(f"{source}: {where}.sets.{key} = {value!r}; expected a single value")
    return dict(sets)


def _check_preset(name: str, where: str, source: str) -> str:
    if name not in PRESETS:
        raise CellwetError(f"{source}: {where}.preset = {name!r}; expected one of {', '.join(sorted(PRESETS))}")
    return name


def parse_variants(table: dict, source: str) -> BenchVariants:
    """Check a variants table (as read from TOML) and return it as :class:`BenchVariants`."""
    _check_table(table, "(top level)", {"scenes": dict, "placement": dict, "rows": dict, "window": list},
                 source)
    builtin = set(builtin_scene_names())
    scenes, boxes = {}, {}
    for label, t in table.get("scenes", {}).items():
        _check_table(t, f"scenes.{label}", _SCENE_KEYS, source)
        if t.get("scene") not in builtin:
            raise CellwetError(f"{source}: scenes.{label}.scene = {t.get('scene')!r}; expected a built-in "
                               f"scene ({', '.join(sorted(builtin))})")
        scenes[label] = (t["scene"], _check_sets(t.get("sets", {}), f"scenes.{label}", source))
        boxes[label] = _check_sets(t.get("paper_box", {}), f"scenes.{label}.paper_box", source)
    if not scenes:
        raise CellwetError(f"{source}: no [scenes.NAME] table; expected at least one")
    placement = {}
    for label, t in table.get("placement", {}).items():
        _check_table(t, f"placement.{label}", _VARIANT_KEYS, source)
        if label in PRESETS:
            raise CellwetError(f"{source}: placement.{label}: a preset's name; give the variant another")
        preset = _check_preset(t.get("preset", "standard"), f"placement.{label}", source)
        placement[label] = (preset, _check_sets(t.get("sets", {}), f"placement.{label}", source))
    rows = _check_table(table.get("rows", {}), "rows", {"study": list}, source).get("study", [])
    for name in rows:
        if name not in PRESETS and name not in placement:
            raise CellwetError(f"{source}: rows.study names {name!r}; expected a preset or a [placement] label")
    window = []
    for i, t in enumerate(table.get("window", [])):
        where = f"window[{i}]"
        _check_table(t, where, _WINDOW_KEYS, source)
        if "label" not in t:
            raise CellwetError(f"{source}: {where}: no label")
        where = f"window[{i}] ({t['label']})"
        kw = dict(t)
        _check_preset(kw.get("preset", "standard"), where, source)
        kw["scenes"] = tuple(kw.get("scenes", ("single",)))
        for s in kw["scenes"]:
            if s not in scenes:
                raise CellwetError(f"{source}: {where}.scenes names {s!r}; expected one of {', '.join(scenes)}")
        if kw.get("fft", "scipy") not in FFTS:
            raise CellwetError(f"{source}: {where}.fft = {kw['fft']!r}; expected one of {', '.join(FFTS)}")
        kw["sets"] = _check_sets(kw.get("sets", {}), where, source)
        if "grid" in kw:
            g = _check_table(kw["grid"], f"{where}.grid", _GRID_KEYS, source)
            if set(g) != set(_GRID_KEYS):
                raise CellwetError(f"{source}: {where}.grid: expected both nx and dt_s")
        if kw.get("variant") is not None and kw["variant"] not in placement:
            raise CellwetError(f"{source}: {where}.variant = {kw['variant']!r}; expected a [placement] label")
        window.append(WindowCase(**kw))
    return BenchVariants(source=source, scenes=scenes, paper_boxes=boxes, placement=placement,
                         rows_study=tuple(rows), window=tuple(window))


def load_variants(path: str | Path | None = None) -> BenchVariants:
    """Read and check a variants file (default: the package's ``variants.toml``)."""
    res = Path(path) if path is not None else resources.files("cellwet.bench") / "variants.toml"
    source = str(res)
    try:
        table = tomllib.loads(res.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CellwetError(f"{source}: not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise CellwetError(f"{source}: not valid TOML ({exc})") from None
    return parse_variants(table, source)
