"""Scenes: geometry + the terms it switches on + parameters, read from TOML and validated.

A scene file has ``name``, ``description``, ``reproduces``, a ``[params]`` table (keys of
:class:`~cellwet.sim.params.PhysicalParams`) and an optional ``[numerics]`` table (keys of
:class:`~cellwet.sim.params.Numerics`, applied over the chosen preset). ``--set KEY=VALUE``
overrides either; ``grid`` (``N`` or ``NX,NY``) and ``domain_um`` (``L`` or ``LX,LY``) are
shorthands.

When a scene sets a domain size but no grid, the grid follows the preset's spacing, so a preset
means one resolution for every scene. A chamber's box height is sized to the chamber
(``h + 2 * substrate_thickness_um``, rounded up to whole rows, the faces centred in it) unless
set. A chamber started symmetric (``chamber_start = symmetric``) has the preset's face sweep off
unless ``face_sweep_period_s`` is set: a sweep carries both faces the same way across the rows, and
a chamber on rows that move under it has no discrete mirror, so a symmetric chamber would not stay
symmetric; a bottom-loaded chamber (the default) keeps the preset's sweep, which averages out where
its faces fall between rows (docs/model.md, "Chambers").
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

from cellwet import CellwetError
from cellwet.sim.params import Numerics, PhysicalParams, preset, preset_overrides, with_overrides

PARAM_KEYS = {f.name for f in fields(PhysicalParams)}
NUMERIC_KEYS = {f.name for f in fields(Numerics)} | {"grid", "domain_um"}


@dataclass(frozen=True)
class Scene:
    name: str
    description: str
    reproduces: str
    params: PhysicalParams
    numerics: Numerics
    preset: str
    source: str


def builtin_scene_names() -> list[str]:
    return sorted(p.name[:-5] for p in resources.files("cellwet.sim.scenes").iterdir()
                  if p.name.endswith(".toml"))


def read_scene_file(name_or_path: str) -> tuple[dict, str]:
    """The raw table of a built-in scene name or a TOML file path."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise CellwetError(f"scene file {path}: not found")
        source = str(path)
        try:
            text = path.read_bytes().decode("utf-8")
        except UnicodeDecodeError:
            raise CellwetError(f"scene file {source}: not a text (UTF-8 TOML) file") from None
        except OSError as exc:
            raise CellwetError(f"scene file {source}: cannot read it ({exc.strerror})") from None
        if "\x00" in text:
            raise CellwetError(f"scene file {source}: not a text (TOML) file (it holds NUL bytes)")
    else:
        names = builtin_scene_names()
        if name_or_path not in names:
            raise CellwetError(f"scene {name_or_path!r}: not a built-in scene ({', '.join(names)}) "
                               "nor a .toml file")
        text = resources.files("cellwet.sim.scenes").joinpath(f"{name_or_path}.toml").read_text()
        source = f"builtin:{name_or_path}"
    try:
        table = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:  # RecursionError: nested too deeply
        raise CellwetError(f"scene file {source}: invalid TOML ({exc})") from None
    return table, source


def parse_value(text: str) -> Any:
    """A --set value: none/null, true/false, int, float, or a string."""
    low = text.strip().lower()
    if low in ("none", "null"):
        return None
    if low in ("true", "false"):
        return low == "true"
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text.strip()


def parse_sets(items: list[str] | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise CellwetError(f"--set {item!r}: expected KEY=VALUE")
        k, v = item.split("=", 1)
        k = k.strip()
        if k in out:  # the last would win silently: a typo'd script runs with one of the two
            raise CellwetError(f"--set {k}: given twice ({k}={out[k]!r} and {item!r}); give each key once")
        if k not in PARAM_KEYS and k not in NUMERIC_KEYS:
            raise CellwetError(f"--set {k}: unknown key; physical keys: {', '.join(sorted(PARAM_KEYS))}; "
                               f"numerics keys: {', '.join(sorted(NUMERIC_KEYS))}")
        out[k] = parse_value(v)
    return out


def _coerce_param(key: str, value: Any) -> Any:
    f = next(f for f in fields(PhysicalParams) if f.name == key)
    if value is None:
        return None
    if f.type in ("float", "float | None") and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if f.type == "int" and isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _expand_numerics(over: dict[str, Any]) -> dict[str, Any]:
    over = dict(over)
    if "grid" in over:
        g = str(over.pop("grid")).split(",")
        try:
            nx, ny = (int(g[0]), int(g[0])) if len(g) == 1 else (int(g[0]), int(g[1]))
        except ValueError:
            raise CellwetError(f"numerics grid: expected N or NX,NY, got {','.join(g)!r}") from None
        over.update(nx=nx, ny=ny)
    if "domain_um" in over:
        d = str(over.pop("domain_um")).split(",")
        try:
            lx, ly = (float(d[0]), float(d[0])) if len(d) == 1 else (float(d[0]), float(d[1]))
        except ValueError:
            raise CellwetError(f"numerics domain_um: expected L or LX,LY, got {','.join(d)!r}") from None
        over.update(domain_x_um=lx, domain_y_um=ly)
    for k in ("nx", "ny", "stokes_max_iter"):
        if k in over and isinstance(over[k], float) and over[k].is_integer():
            over[k] = int(over[k])
    for k, v in list(over.items()):
        if k not in ("nx", "ny", "stokes_max_iter") and isinstance(v, int) and not isinstance(v, bool):
            over[k] = float(v)
    return over


def _even(n: float) -> int:
    return max(8, 2 * int(math.ceil(n / 2 - 1e-9)))


def build_scene(name_or_path: str, *, preset_name: str = "standard",
                sets: dict[str, Any] | None = None) -> Scene:
    """Read a scene, apply a preset and overrides, size the box, validate everything."""
    table, source = read_scene_file(name_or_path)
    unknown = set(table) - {"name", "description", "reproduces", "params", "numerics"}
    if unknown:
        raise CellwetError(f"scene {source}: unknown table or key {sorted(unknown)[0]!r}")
    for key in ("params", "numerics"):
        if key in table and not isinstance(table[key], dict):
            raise CellwetError(f"scene {source}: {key} = {table[key]!r}; expected a table "
                               f"([{key}] with KEY = VALUE lines)")
    for key in ("name", "description", "reproduces"):
        if key in table and not isinstance(table[key], str):
            raise CellwetError(f"scene {source}: {key} = {table[key]!r}; expected a string")
    for key, v in list(table.get("params", {}).items()) + list(table.get("numerics", {}).items()):
        if isinstance(v, (dict, list)):
            raise CellwetError(f"scene {source}: {key} = {v!r}; expected a single value")
    sets = dict(sets or {})
    praw = dict(table.get("params", {}))
    nraw = _expand_numerics(table.get("numerics", {}))
    for k, v in sets.items():
        (praw if k in PARAM_KEYS else nraw)[k] = v
    nraw = _expand_numerics(nraw)
    for k in praw:
        if k not in PARAM_KEYS:
            raise CellwetError(f"scene {source}: unknown parameter {k!r}")
    params = PhysicalParams(**{k: _coerce_param(k, v) for k, v in praw.items()})
    base = preset(preset_name)
    # keep the preset's spacing where the scene or user resizes the box without a grid
    if params.chamber_height_um is not None and "domain_y_um" not in nraw:
        thick = nraw.get("substrate_thickness_um", base.substrate_thickness_um)
        nraw["domain_y_um"] = params.chamber_height_um + 2 * thick
    if "domain_x_um" in nraw and "nx" not in nraw:
        nraw["nx"] = _even(nraw["domain_x_um"] / base.dx_um)
    if "domain_y_um" in nraw and "ny" not in nraw:
        ny = _even(nraw["domain_y_um"] / base.dy_um)
        nraw["ny"] = ny
        if params.chamber_height_um is not None:
            nraw["domain_y_um"] = ny * base.dy_um  # the extra fraction of a cell goes into the slabs
    if (params.chamber_height_um is not None and "face_sweep_period_s" not in nraw
            and nraw.get("chamber_start", base.chamber_start) == "symmetric"):
        nraw["face_sweep_period_s"] = 0.0
    numerics = with_overrides(base, preset_overrides(nraw))
    return Scene(str(table.get("name", Path(source).stem)), str(table.get("description", "")),
                 str(table.get("reproduces", "")), params, numerics, preset_name, source)
