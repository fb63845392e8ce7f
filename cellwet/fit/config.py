"""FIT.toml: what a fit of the chamber model to an experiment frees, fixes and compares.

A configuration names the preset, the observables that enter the likelihood, the free parameters
(each with bounds and a prior), the fixed ones, and the settings of the likelihood, the design and
the sampler::

    preset = "standard"
    observables = ["vx_um_per_s", "contact_ratio_bottom_over_top"]

    [free]
    "adhesion_pN[PDMS]" = {min = 10.0, max = 50.0}
    "adhesion_pN[PEG]" = {min = 2.0, max = 30.0}
    adhesion_top_pN = {min = 10.0, max = 50.0, prior = "normal", mean = 30.0, sd = 10.0}

    [fixed]
    max_time_s = 600.0

    [likelihood]
    form = "student_t"            # or "normal"
    discrepancy_relative = 0.0    # model discrepancy, a fraction of the model's value
    min_days = 2

    [design]
    n_points = 24
    refine_points = 8
    seed = 0

    [sampler]
    n_walkers = 32
    n_steps = 3000
    burn = 1000
    seed = 1

``adhesion_pN[COATING]`` is the bottom adhesion of the experiment's ``bottom_coating`` COATING;
every coating in the data needs one, free or fixed. Any other key of the chamber scene's physical
parameters (``protrusion_coefficient``, ``friction_Pa_s_per_um``, ...) may be free (global: the
same in every condition) or fixed; numerics keys (``max_time_s``, ...) may be fixed. The chamber
height is the data's and cannot be set. H_eff is not an observable: an experiment does not measure
it. Every refusal is one :class:`cellwet.CellwetError` line naming the file and the key.
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cellwet import CellwetError

OBSERVABLES = ("vx_um_per_s", "contact_ratio_bottom_over_top")
OBSERVABLE_ALIASES = {"vx": "vx_um_per_s", "v_x": "vx_um_per_s", "speed": "vx_um_per_s",
                      "contact_ratio": "contact_ratio_bottom_over_top"}
NEVER_OBSERVED = {"effective_height_um", "h_eff", "H_eff", "effective_height"}
PRIORS = ("uniform", "normal")
TOP_KEYS = {"preset", "scene", "observables", "free", "fixed", "likelihood", "design", "sampler"}
LIKELIHOOD_KEYS = {"form", "discrepancy_relative", "model_relative_error", "min_days"}
DESIGN_KEYS = {"n_points", "refine_points", "seed"}
SAMPLER_KEYS = {"n_walkers", "n_steps", "burn", "thin", "seed"}
FREE_KEYS = {"min", "max", "prior", "mean", "sd"}
# a fit design is tens to hundreds of points (each run once per condition); more is a typo
MAX_DESIGN_POINTS = 10_000
# a normal prior with less of its mass within the bounds is a typo (emcee would start nowhere)
MIN_PRIOR_MASS = 1e-6

# The model's own numerical error in speed, relative, per preset (docs/fit.md, "Likelihood"). Sources:
# `standard` 3%: docs/validation.md, "The default reading: standard against accurate" (every Fig. 2
# and 3 point under eta_a = 250 pN, band_rule = sum: gaps -1.2 to +2.6%, the largest |gap| 2.6% at
# h = 10 um). `accurate` 1%: its gap to the refined-rows run at h = 4 um (-0.81%, docs/validation.md
# "Refined rows at h = 4 um"), measured under the reading `printed` (1000 pN): no finer run exists at
# the default reading. The same fraction is used for the contact ratio (no preset comparison measures
# contact lengths: an assumption, stated in fit.json). `draft` has none: at the default reading its
# chamber speeds are -7.5% to +149% off `standard` at the demo's six points (docs/fit.md, "Draft in a
# chamber"), too far for a fit; `paper` is not measured at steady state. Both need
# likelihood.model_relative_error.
MODEL_RELATIVE_ERROR = {"accurate": 0.01, "standard": 0.03}
UNMEASURED_WHY = {
    "draft": "at the default reading its chamber speeds are -7.5% to +149% off standard at the demo's six points "
             "(docs/fit.md, \"Draft in a chamber\"): fit at standard, or give the error you accept",
    "paper": "it has no measured steady-state error",
}

_COATING_KEY = re.compile(r"^adhesion_pN\[([^\[\]]+)\]$")


@dataclass(frozen=True)
class FreeParameter:
    """One free parameter: its name (a scene key, or ``adhesion_pN[COATING]``), bounds and prior.

    ``prior`` "uniform" on [``min``, ``max``], or "normal" (``mean``, ``sd``) truncated to the bounds.
    """

    name: str
    min: float
    max: float
    prior: str = "uniform"
    mean: float | None = None
    sd: float | None = None

    @property
    def coating(self) -> str | None:
        """The bottom coating of an ``adhesion_pN[COATING]`` parameter (None otherwise)."""
        m = _COATING_KEY.match(self.name)
        return m.group(1) if m else None


@dataclass(frozen=True)
class FitConfig:
    """A checked FIT.toml (:func:`read_fit_config`, :func:`parse_fit_config`)."""

    source: str
    preset: str
    observables: tuple[str, ...]
    free: tuple[FreeParameter, ...]
    fixed: dict = field(default_factory=dict)
    likelihood_form: str = "student_t"
    discrepancy_relative: float = 0.0
    model_relative_error: float = 0.05
    model_relative_error_source: str = ""
    min_days: int = 2
    n_design: int = 0
    n_refine: int = 0
    design_seed: int = 0
    n_walkers: int = 0
    n_steps: int = 3000
    burn: int = 1000
    thin: int = 1
    sampler_seed: int = 1
    sha256: str = ""

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.free)

    def to_dict(self) -> dict[str, Any]:
        from dataclasses import asdict

        return asdict(self)


def read_fit_config(path: str | Path, **kw) -> FitConfig:
    """Read and check FIT.toml; one :class:`CellwetError` line naming the file (and key) otherwise."""
    p = Path(path)
    if not p.is_file():
        raise CellwetError(f"--config {p}: file not found (expected a FIT.toml fit configuration)")
    try:
        raw = p.read_bytes()
        doc = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise CellwetError(f"{p}: not a valid TOML file ({' '.join(str(exc).split())})") from None
    except OSError as exc:
        raise CellwetError(f"--config {p}: cannot read it ({exc.strerror or exc})") from None
    return parse_fit_config(doc, source=str(p), sha256=hashlib.sha256(raw).hexdigest(), **kw)


def _number(src: str, key: str, v, *, integer: bool = False, lo: float | None = None,
            lo_open: bool = False, hi: float | None = None, why: str = "") -> float:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if integer:
        ok = ok and float(v).is_integer()
    if ok and lo is not None:
        ok = v > lo if lo_open else v >= lo
    if ok and hi is not None:
        ok = v <= hi
    if not ok:
        what = "an integer" if integer else "a finite number"
        if lo is not None:
            what += f" {'>' if lo_open else '>='} {lo:g}"
        if hi is not None:
            what += f"{' and' if lo is not None else ''} <= {hi:g}"
        raise CellwetError(f"{src}: {key} = {v!r}; expected {what}{why}")
    return int(v) if integer else float(v)


def _table(src: str, doc: dict, name: str, allowed: set[str]) -> dict:
    t = doc.get(name, {})
    if not isinstance(t, dict):
        raise CellwetError(f"{src}: {name} must be a table ([{name}]), got {t!r}")
    for k in t:
        if k not in allowed:
            raise CellwetError(f"{src}: unknown key {name}.{k}; expected one of {', '.join(sorted(allowed))}")
    return t


def _scene_keys() -> tuple[set[str], set[str]]:
    from cellwet.sim.scene import NUMERIC_KEYS, PARAM_KEYS

    return set(PARAM_KEYS), set(NUMERIC_KEYS)


def _free_parameter(src: str, name: str, spec, param_keys: set[str]) -> FreeParameter:
    key = f"free.{name}"
    if name in ("chamber_height_um", "adhesion_pN"):
        why = ("the chamber height is the data's (chamber_height_um of cells.csv)" if name == "chamber_height_um"
               else "name the bottom coating: adhesion_pN[COATING], e.g. adhesion_pN[PDMS]")
        raise CellwetError(f"{src}: {key} cannot be free ({why})")
    if not _COATING_KEY.match(name) and name not in param_keys:
        raise CellwetError(f"{src}: unknown key {key}; expected adhesion_pN[COATING], adhesion_top_pN or a "
                           f"physical parameter of the chamber scene")
    if not isinstance(spec, dict):
        raise CellwetError(f"{src}: {key} = {spec!r}; expected a table {{min = ..., max = ...}}")
    for k in spec:
        if k not in FREE_KEYS:
            raise CellwetError(f"{src}: unknown key {key}.{k}; expected one of {', '.join(sorted(FREE_KEYS))}")
    for k in ("min", "max"):
        if k not in spec:
            raise CellwetError(f"{src}: {key}.{k} missing (a free parameter needs bounds min and max)")
    lo, hi = _number(src, f"{key}.min", spec["min"]), _number(src, f"{key}.max", spec["max"])
    if not lo < hi:
        raise CellwetError(f"{src}: {key}: bounds min = {lo:g}, max = {hi:g}; expected min < max")
    prior = spec.get("prior", "uniform")
    if prior not in PRIORS:
        raise CellwetError(f"{src}: {key}.prior = {prior!r}; expected one of {', '.join(PRIORS)}")
    mean = sd = None
    if prior == "normal":
        for k in ("mean", "sd"):
            if k not in spec:
                raise CellwetError(f"{src}: {key}.{k} missing (a normal prior needs mean and sd)")
        mean = _number(src, f"{key}.mean", spec["mean"])
        sd = _number(src, f"{key}.sd", spec["sd"], lo=0.0, lo_open=True)
        _check_prior_mass(src, key, lo, hi, mean, sd)
    else:
        for k in ("mean", "sd"):
            if k in spec:
                raise CellwetError(f"{src}: {key}.{k}: only for prior = \"normal\" (the prior is {prior})")
    return FreeParameter(name, lo, hi, prior, mean, sd)


def _check_prior_mass(src: str, key: str, lo: float, hi: float, mean: float, sd: float) -> None:
    """A normal prior truncated to [lo, hi] needs some of its mass there (else no walker can start)."""
    from scipy.stats import norm

    mass = float(norm.cdf(hi, mean, sd) - norm.cdf(lo, mean, sd))
    if not mass >= MIN_PRIOR_MASS:
        raise CellwetError(f"{src}: {key}: the normal prior (mean = {mean:g}, sd = {sd:g}) has {mass:.3g} of its "
                           f"mass within the bounds [{lo:g}, {hi:g}]; expected at least {MIN_PRIOR_MASS:g} "
                           "(put the mean near the bounds, or widen sd or the bounds)")


def _observable_names(src: str, obs) -> list[str]:
    if obs is None:
        raise CellwetError(f"{src}: observables missing; expected a list of {', '.join(OBSERVABLES)}")
    if isinstance(obs, str):
        obs = [obs]
    if not isinstance(obs, list) or not obs or not all(isinstance(o, str) for o in obs):
        raise CellwetError(f"{src}: observables = {obs!r}; expected a non-empty list of names (strings) of "
                           f"{', '.join(OBSERVABLES)}")
    names = []
    for o in obs:
        if o in NEVER_OBSERVED:
            raise CellwetError(f"{src}: observables: {o!r} is not an observable (H_eff is not measured by "
                               "the experiment; it never enters a fit)")
        o2 = OBSERVABLE_ALIASES.get(o, o)
        if o2 not in OBSERVABLES:
            raise CellwetError(f"{src}: observables: unknown observable {o!r}; expected {', '.join(OBSERVABLES)}")
        if o2 in names:
            raise CellwetError(f"{src}: observables: {o!r} given twice")
        names.append(o2)
    return names


def _trial_height(fixed: dict, free) -> float:
    """A chamber height the model takes at any interface width of the config (the chamber scene's
    6 um, or more): the data's heights are checked by each run."""
    eps = [p.max for p in free if p.name == "interface_width_um"]
    v = fixed.get("interface_width_um")
    if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
        eps.append(v)
    return max([6.0] + [2.0 * e for e in eps])


def _scene_refusal(preset: str, point: dict) -> str:
    """Why the chamber scene refuses these settings ("" if it takes them): the model's own checks."""
    from cellwet.sim.scene import build_scene

    try:
        build_scene("chamber", preset_name=preset, sets=point)
    except (CellwetError, TypeError, ValueError, OverflowError) as exc:
        return " ".join(str(exc).split()) or type(exc).__name__
    return ""


def _check_against_model(src: str, preset: str, free, fixed: dict) -> None:
    """Build the chamber scene's parameters (no run) with each fixed value, then with each free
    parameter at its bounds and midpoint: a value the model refuses is named here by its key, not
    by a design run."""
    scene_fixed = {k: v for k, v in fixed.items() if not _COATING_KEY.match(k)}
    base = {"chamber_height_um": _trial_height(fixed, free)}
    if why := _scene_refusal(preset, {**base, **scene_fixed}):
        # together first (a key may be valid only beside another: frame_velocity_um_per_s with
        # frame = "constant"); then, to name it, the first the model refuses alone
        for k, v in scene_fixed.items():
            if alone := _scene_refusal(preset, {**base, k: v}):
                raise CellwetError(f"{src}: fixed.{k} = {v!r}: {alone}")
        raise CellwetError(f"{src}: [fixed]: the values together: {why}")
    for p in free:
        key = "adhesion_pN" if p.coating else p.name
        for at, x in (("min", p.min), ("max", p.max), ("midpoint", 0.5 * (p.min + p.max))):
            if why := _scene_refusal(preset, {**base, **scene_fixed, key: x}):
                raise CellwetError(f"{src}: free.{p.name}: at its {at} {x:g}: {why}; give bounds within the "
                                   "parameter's valid range (or fix it in [fixed])")


def parse_fit_config(doc: dict, *, source: str = "FIT.toml", sha256: str = "") -> FitConfig:
    """A :class:`FitConfig` from a parsed TOML document (see the module doc for the keys)."""
    src = source
    for k in doc:
        if k not in TOP_KEYS:
            raise CellwetError(f"{src}: unknown key {k!r}; expected one of {', '.join(sorted(TOP_KEYS))}")
    scene = doc.get("scene", "chamber")
    if scene != "chamber":
        raise CellwetError(f"{src}: scene = {scene!r}; only the chamber scene is fitted")
    preset = doc.get("preset", "standard")
    from cellwet.sim.params import PRESETS

    if not isinstance(preset, str) or preset not in PRESETS:
        raise CellwetError(f"{src}: preset = {preset!r}; expected one of {', '.join(sorted(PRESETS))}")

    names = _observable_names(src, doc.get("observables"))

    param_keys, numeric_keys = _scene_keys()
    free_t = doc.get("free")
    if not isinstance(free_t, dict) or not free_t:
        raise CellwetError(f"{src}: free missing or empty; expected a [free] table with at least one "
                           "parameter {min = ..., max = ...}")
    free = tuple(_free_parameter(src, n, s, param_keys) for n, s in free_t.items())

    fixed_t = doc.get("fixed", {})
    if not isinstance(fixed_t, dict):
        raise CellwetError(f"{src}: fixed must be a table ([fixed]), got {fixed_t!r}")
    fixed = {}
    for k, v in fixed_t.items():
        key = f"fixed.{k}"
        if k == "chamber_height_um":
            raise CellwetError(f"{src}: {key}: the chamber height is the data's (cells.csv), not the config's")
        if k == "adhesion_pN":
            raise CellwetError(f"{src}: {key}: name the bottom coating, adhesion_pN[COATING]")
        if not _COATING_KEY.match(k) and k not in param_keys and k not in numeric_keys:
            raise CellwetError(f"{src}: unknown key {key}; expected a parameter or numerics key of the "
                               "chamber scene, or adhesion_pN[COATING]")
        if k in free_t:
            raise CellwetError(f"{src}: {key}: also free; a parameter is free or fixed, not both")
        if isinstance(v, (dict, list)):
            raise CellwetError(f"{src}: {key} = {v!r}; expected a single value")
        if _COATING_KEY.match(k):
            v = _number(src, key, v, lo=0.0, why=" (the coating's bottom adhesion, pN)")
        fixed[k] = v
    if "adhesion_top_pN" not in free_t and "adhesion_top_pN" not in fixed:
        raise CellwetError(f"{src}: adhesion_top_pN missing; give it in [free] or [fixed] (the top face's "
                           "adhesion, pN)")

    _check_against_model(src, preset, free, fixed)

    lk = _table(src, doc, "likelihood", LIKELIHOOD_KEYS)
    form = lk.get("form", "student_t")
    if form not in ("student_t", "normal"):
        raise CellwetError(f"{src}: likelihood.form = {form!r}; expected \"student_t\" or \"normal\"")
    disc = _number(src, "likelihood.discrepancy_relative", lk.get("discrepancy_relative", 0.0), lo=0.0)
    if "model_relative_error" in lk:
        mre = _number(src, "likelihood.model_relative_error", lk["model_relative_error"], lo=0.0)
        mre_src = f"{src}: likelihood.model_relative_error"
    elif preset in MODEL_RELATIVE_ERROR:
        mre = MODEL_RELATIVE_ERROR[preset]
        mre_src = (f"preset {preset}: cellwet.fit.config.MODEL_RELATIVE_ERROR (docs/validation.md, "
                   "docs/performance.md; see docs/fit.md)")
    else:
        why = UNMEASURED_WHY.get(preset, "it has no measured steady-state error")
        raise CellwetError(f"{src}: likelihood.model_relative_error missing: preset {preset!r} has no model error "
                           f"the fit can use ({why}; measured: {', '.join(sorted(MODEL_RELATIVE_ERROR))})")
    min_days = _number(src, "likelihood.min_days", lk.get("min_days", 2), integer=True, lo=2)

    d = len(free)
    ds = _table(src, doc, "design", DESIGN_KEYS)
    big = " (a fit design is tens to hundreds of points, each run once per condition)"
    n_design = _number(src, "design.n_points", ds.get("n_points", max(10 * d, 12)), integer=True, lo=d + 2,
                       hi=MAX_DESIGN_POINTS, why=big)
    n_refine = _number(src, "design.refine_points", ds.get("refine_points", 0), integer=True, lo=0,
                       hi=MAX_DESIGN_POINTS, why=big)
    dseed = _number(src, "design.seed", ds.get("seed", 0), integer=True, lo=0)

    sm = _table(src, doc, "sampler", SAMPLER_KEYS)
    nw_default = max(16, 4 * d + (4 * d) % 2)
    n_walkers = _number(src, "sampler.n_walkers", sm.get("n_walkers", nw_default), integer=True, lo=2 * d + 2)
    if n_walkers % 2:
        raise CellwetError(f"{src}: sampler.n_walkers = {n_walkers}; expected an even number")
    n_steps = _number(src, "sampler.n_steps", sm.get("n_steps", 3000), integer=True, lo=10)
    burn = _number(src, "sampler.burn", sm.get("burn", n_steps // 3), integer=True, lo=0)
    if burn >= n_steps:
        raise CellwetError(f"{src}: sampler.burn = {burn}; expected fewer than sampler.n_steps = {n_steps}")
    thin = _number(src, "sampler.thin", sm.get("thin", 1), integer=True, lo=1)
    sseed = _number(src, "sampler.seed", sm.get("seed", 1), integer=True, lo=0)
    return FitConfig(source=src, preset=preset, observables=tuple(names), free=free, fixed=fixed,
                     likelihood_form=form, discrepancy_relative=disc, model_relative_error=mre,
                     model_relative_error_source=mre_src, min_days=min_days, n_design=n_design,
                     n_refine=n_refine, design_seed=dseed, n_walkers=n_walkers, n_steps=n_steps, burn=burn,
                     thin=thin, sampler_seed=sseed, sha256=sha256)


def check_against_data(cfg: FitConfig, coatings) -> None:
    """Every bottom coating of the data has an adhesion (free or fixed); a coating the config names
    but the data lacks is refused too (a typo would otherwise fit nothing)."""
    named = {p.coating for p in cfg.free if p.coating} | {
        m.group(1) for k in cfg.fixed if (m := _COATING_KEY.match(k))}
    for c in sorted(set(coatings)):
        if c not in named:
            raise CellwetError(f"{cfg.source}: adhesion_pN[{c}] missing; the data has a {c} bottom: give its "
                               "adhesion in [free] or [fixed]")
    for c in sorted(named - set(coatings)):
        where = "free" if any(p.coating == c for p in cfg.free) else "fixed"
        raise CellwetError(f"{cfg.source}: {where}.adhesion_pN[{c}]: no {c} bottom in the data (its coatings: "
                           f"{', '.join(sorted(set(coatings)))})")
