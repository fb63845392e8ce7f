"""The simulator's validation study, one command: ``cellwet validate --out DIR``.

* ``young``: static wetting against Young's law ``cos(theta) = A/gamma - 1`` for A = 10, 20, 30 pN
  at interface widths eps = 2, 1.5, 1 um (delta = eps/2, grid refined to keep the preset's eps/dx,
  dt scaled with dx^2).
* ``fig2``: steady speed, H_eff and speed x H_eff of a crawling cell on one substrate over
  A = 10, 20, 30, 40 pN (paper Fig. 2b).
* ``convergence``: steady speed and H_eff at A = 20 pN on successively finer grids (dt scaled with
  dx^2), so that the error of each preset can be read off against the finest.

Each run goes to a process pool (``--jobs``); results are written as CSV and a markdown table.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import pandas as pd

from cellwet import CellwetError
from cellwet.outputs import atomic_write_text, prepare_out_dir, provenance, releases_out_dirs, write_csv, write_json
from cellwet.parallel import ordered_map, process_pool
from cellwet.sim.observables import young_cap
from cellwet.sim.params import preset
from cellwet.sim.results import run_scene
from cellwet.sim.run import SimulationError
from cellwet.sim.scene import build_scene

BASE_DX = 50.0 / 128  # the standard preset's spacing
BASE_DT = 1e-2


def _even(n: float) -> int:
    return 2 * int(math.ceil(n / 2))


def refined_sets(dx_um: float, *, lx: float = 50.0, ly: float = 25.0) -> dict:
    """Grid and dt for a spacing dx (dt scaled as dx^2 from the standard preset)."""
    nx, ny = _even(lx / dx_um), _even(ly / dx_um)
    dt = min(2e-2, BASE_DT * (lx / nx / BASE_DX) ** 2)
    return {"nx": nx, "ny": ny, "domain_x_um": lx, "domain_y_um": ly, "dt_s": round(dt, 6)}


def _run(job: dict) -> dict:
    t0 = time.perf_counter()
    try:
        sc = build_scene(job["scene"], preset_name="standard", sets=job["sets"])
        _, _, _, s = run_scene(sc)
        keep = ("speed_um_per_s", "effective_height_um", "cell_length_um", "contact_length_bottom_um",
                "contact_angle_deg", "cap_height_um", "cap_base_length_um", "steady", "sim_time_s",
                "steps", "max_area_drift", "stokes_iterations_per_step")
        out = {k: s[k] for k in keep}
        out["error"] = ""
    except SimulationError as exc:
        out = {"error": str(exc)}
    out["wall_s"] = time.perf_counter() - t0
    return {**job["label"], **out}


def young_jobs(eps_list=(2.0, 1.5, 1.0), adhesions=(10.0, 20.0, 30.0)) -> list[dict]:
    jobs = []
    for eps in eps_list:
        dx = BASE_DX * eps / 2.0
        for a in adhesions:
            sets = {**refined_sets(dx), "adhesion_pN": a, "interface_width_um": eps,
                    "substrate_width_um": eps / 2}
            jobs.append({"scene": "static_wetting", "sets": sets,
                         "label": {"study": "young", "adhesion_pN": a, "interface_width_um": eps,
                                   "nx": sets["nx"], "ny": sets["ny"], "dt_s": sets["dt_s"]}})
    return jobs


def fig2_jobs(adhesions=(10.0, 20.0, 30.0, 40.0), max_time_s: float = 400.0) -> list[dict]:
    return [{"scene": "single_substrate", "sets": {"adhesion_pN": a, "max_time_s": max_time_s},
             "label": {"study": "fig2", "adhesion_pN": a}} for a in adhesions]


def convergence_jobs(dx_list=(50 / 64, 50 / 96, 50 / 128, 50 / 192, 50 / 256),
                     max_time_s: float = 400.0) -> list[dict]:
    jobs = []
    for dx in dx_list:
        sets = {**refined_sets(dx), "adhesion_pN": 20.0, "max_time_s": max_time_s}
        jobs.append({"scene": "single_substrate", "sets": sets,
                     "label": {"study": "convergence", "adhesion_pN": 20.0, "dx_um": 50.0 / sets["nx"],
                               "nx": sets["nx"], "ny": sets["ny"], "dt_s": sets["dt_s"]}})
    return jobs


def young_table(df: pd.DataFrame) -> pd.DataFrame:
    d = df[df.study == "young"].copy()
    if d.empty:
        return d
    y = d.apply(lambda r: pd.Series(young_cap(120.0, r.adhesion_pN, 20.0)), axis=1)
    d["young_angle_deg"] = y["contact_angle_deg"]
    d["young_height_um"] = y["height_um"]
    d["young_base_um"] = y["base_length_um"]
    d["angle_error_deg"] = d["contact_angle_deg"] - d["young_angle_deg"]
    return d


CONVERGENCE_NX = (64, 96, 128, 192, 256)
# the options' ranges (the command line checks the same at parse time, cellwet/cli.py)
EPS_RANGE_UM = (0.5, 4.0)  # 0.5 um: a 512 x 256 grid at dt 6e-4 s; 4 um: half the cell's radius
YOUNG_ADHESION_RANGE_PN = (0.0, 40.0)  # open: Young's law needs 0 < A < 2 gamma = 40 pN
NX_RANGE = (16, 1024)  # the convergence grids (even nx; ny = nx / 2)
MAX_TIME_RANGE_S = (2.0, 1e4)  # a speed needs samples over a few seconds


def check_options(*, studies=("young", "fig2", "convergence"), jobs: int = 2, eps_list=None,
                  young_adhesions=None, finest_nx=None, max_time_s=None, convergence_nx=None,
                  quick: bool = False) -> None:
    """Refuse, before anything runs, an option out of its range or one that leaves a study
    nothing to run, in one line naming the option and what it expects."""
    def bad(option: str, value, expected: str) -> CellwetError:
        return CellwetError(f"{option} {value!r}: expected {expected}")

    unknown = [s for s in studies if s not in ("young", "fig2", "convergence")]
    if unknown or not studies:
        raise bad("--study", unknown[0] if unknown else "", "young, fig2 or convergence")
    if not (isinstance(jobs, int) and jobs >= 1):
        raise bad("--jobs", jobs, "an integer >= 1")
    lo, hi = EPS_RANGE_UM
    for e in eps_list or ():
        if not (isinstance(e, (int, float)) and lo <= e <= hi):
            raise bad("--eps", e, f"an interface width from {lo:g} to {hi:g} um")
    lo, hi = YOUNG_ADHESION_RANGE_PN
    for a in young_adhesions or ():
        if not (isinstance(a, (int, float)) and lo < a < hi):
            raise bad("--young-adhesion", a, f"an adhesion above {lo:g} and below {hi:g} pN (Young's law "
                      "needs 0 < A < 2 gamma)")
    lo, hi = NX_RANGE
    for n in convergence_nx or ():
        if not (isinstance(n, int) and lo <= n <= hi and n % 2 == 0):
            raise bad("--convergence-nx", n, f"an even grid size from {lo} to {hi}")
    if finest_nx is not None and not (isinstance(finest_nx, int) and lo <= finest_nx <= hi):
        raise bad("--finest-nx", finest_nx, f"a grid size from {lo} to {hi}")
    lo, hi = MAX_TIME_RANGE_S
    if max_time_s is not None and not (isinstance(max_time_s, (int, float)) and lo <= max_time_s <= hi):
        raise bad("--max-time-s", max_time_s, f"a time limit from {lo:g} to {hi:g} s")
    twice = sorted({n for n in convergence_nx or () if list(convergence_nx).count(n) > 1})
    if twice:
        raise bad("--convergence-nx", twice[0], "each grid once (it is given twice)")
    if convergence_nx and finest_nx is not None and max(convergence_nx) > finest_nx:
        raise bad("--convergence-nx", max(convergence_nx), f"a grid no finer than --finest-nx {finest_nx} (both "
                  "given: name the grids, or cap the ladder)")
    if "convergence" in studies and convergence_nx and len(convergence_nx) < 2:
        raise bad("--convergence-nx", convergence_nx[0], "at least two grids (a convergence study compares them)")
    if "convergence" in studies and finest_nx is not None:
        ladder = tuple(convergence_nx or ((64, 128) if quick else CONVERGENCE_NX))
        kept = [n for n in ladder if n <= finest_nx]
        if len(kept) < 2:
            raise bad("--finest-nx", finest_nx, f"at least {sorted(ladder)[1]}: "
                      f"a convergence study needs two grids of its ladder ({', '.join(map(str, ladder))})")




@releases_out_dirs
def run_validation(out: str | Path, *, studies=("young", "fig2", "convergence"), jobs: int = 2,
                   quick: bool = False, force: bool = False, eps_list=None, young_adhesions=None,
                   finest_nx: int | None = None, max_time_s: float | None = None,
                   convergence_nx=None) -> dict:
    """Run the chosen studies. ``eps_list`` and ``young_adhesions`` narrow the Young study,
    ``finest_nx`` caps the convergence ladder (``convergence_nx`` picks its levels), ``max_time_s`` the crawling runs' time limit.
    Each is range-checked first (:func:`check_options`)."""
    check_options(studies=studies, jobs=jobs, eps_list=eps_list, young_adhesions=young_adhesions,
                  finest_nx=finest_nx, max_time_s=max_time_s, convergence_nx=convergence_nx, quick=quick)
    outp = prepare_out_dir(out, force=force)
    t_max = max_time_s or (100.0 if quick else 400.0)
    todo = []
    if "young" in studies:
        todo += young_jobs(eps_list=tuple(eps_list or ((2.0,) if quick else (2.0, 1.5, 1.0))),
                           adhesions=tuple(young_adhesions or (10.0, 20.0, 30.0)))
    if "fig2" in studies:
        todo += fig2_jobs(max_time_s=t_max)
    if "convergence" in studies:
        ladder = tuple(convergence_nx or ((64, 128) if quick else CONVERGENCE_NX))
        ladder = [n for n in ladder if finest_nx is None or n <= finest_nx]
        todo += convergence_jobs(dx_list=tuple(50.0 / n for n in ladder), max_time_s=t_max)
    # longest first, so the pool finishes together
    todo.sort(key=lambda j: -(j["sets"].get("nx", 128) ** 2 / j["sets"].get("dt_s", BASE_DT)))
    big = todo[0]["sets"] if todo else {}
    print(f"validate: {len(todo)} runs on {jobs} process(es); the largest grid is "
          f"{big.get('nx', 128)} x {big.get('ny', 64)} with dt_s = {big.get('dt_s', BASE_DT):g} "
          "(a line per finished run follows)", flush=True)
    rows = []
    with process_pool(jobs) as ex:
        for i, r in enumerate(ordered_map(ex, _run, todo)):
            rows.append(r)
            print(f"[{i + 1}/{len(todo)}] {r}", flush=True)
            write_csv(outp / "validation.csv", pd.DataFrame(rows))
    df = pd.DataFrame(rows)
    parts = []
    yt = young_table(df)
    if len(yt):
        write_csv(outp / "young.csv", yt)
        parts.append("## Young's law\n\n" + yt[["adhesion_pN", "interface_width_um", "nx", "ny", "dt_s",
                                                  "contact_angle_deg", "young_angle_deg", "angle_error_deg",
                                                  "cap_height_um", "young_height_um", "cap_base_length_um",
                                                  "young_base_um", "max_area_drift", "steady"]]
                     .to_string(index=False))
    f2 = df[df.study == "fig2"].copy()
    if len(f2):
        f2["speed_um_per_min"] = 60 * f2["speed_um_per_s"]
        f2["speed_times_heff_um2_per_s"] = f2["speed_um_per_s"] * f2["effective_height_um"]
        write_csv(outp / "fig2.csv", f2)
        parts.append("## Fig. 2\n\n" + f2.to_string(index=False))
    cv = df[df.study == "convergence"].copy()
    if len(cv):
        finest = cv.loc[cv["nx"].idxmax()]
        cv["speed_rel_to_finest"] = cv["speed_um_per_s"] / finest["speed_um_per_s"] - 1
        cv["heff_rel_to_finest"] = cv["effective_height_um"] / finest["effective_height_um"] - 1
        write_csv(outp / "convergence.csv", cv)
        parts.append("## Convergence (A = 20 pN)\n\n" + cv.to_string(index=False))
    atomic_write_text(outp / "validation.md", "# cellwet validation\n\n" + "\n\n".join(parts) + "\n")
    write_json(outp / "run.json", provenance(command="validate", studies=list(studies), quick=quick,
                                             eps_list=eps_list, young_adhesions=young_adhesions,
                                             finest_nx=finest_nx, max_time_s=t_max,
                                             standard=preset("standard").to_dict()))
    return {"table": "\n\n".join(parts), "n_runs": len(rows)}
