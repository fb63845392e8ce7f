"""Stability at the extremes: ``cellwet bench --suite extremes``.

Each case pushes one parameter or numerical setting to an extreme and records what happened:
``ran`` (steady state or the time limit, with speed and H_eff), ``stopped`` (a guard ended the run
and said which limit), or ``refused`` (a limit computable before the run was violated). Nothing
else is an acceptable outcome: an uncaught exception is reported as ``crashed`` and counts as a bug.
"""

from __future__ import annotations

import time
from pathlib import Path

import pandas as pd

from cellwet import CellwetError
from cellwet.outputs import (atomic_write_text, markdown_table, prepare_out_dir, provenance, releases_out_dirs,
                             write_csv, write_json)
from cellwet.sim.results import run_scene
from cellwet.sim.run import SimulationError
from cellwet.sim.scene import build_scene

T_CASE_S = 60.0

# (case, scene, sets); A >= 2 gamma = 40 pN is complete wetting by Young's law
CASES: list[tuple[str, str, dict]] = [
    ("no adhesion A = 0", "single_substrate", {"adhesion_pN": 0.0}),
    ("complete wetting A = 2 gamma = 40", "single_substrate", {"adhesion_pN": 40.0}),
    ("beyond complete wetting A = 80", "single_substrate", {"adhesion_pN": 80.0}),
    ("friction xi_s = 1e3", "single_substrate", {"friction_Pa_s_per_um": 1000.0}),
    ("friction xi_s = 1e3, A = 10", "single_substrate", {"friction_Pa_s_per_um": 1000.0, "adhesion_pN": 10.0}),
    ("viscosity nu = 10 (1/10)", "single_substrate", {"viscosity_pN_s_per_um": 10.0}),
    ("viscosity nu = 1e4 (x100)", "single_substrate", {"viscosity_pN_s_per_um": 1e4}),
    ("protrusion eta_a = 25 pN (1/10)", "single_substrate", {"protrusion_coefficient": 25.0}),
    ("protrusion eta_a = 2500 pN (x10)", "single_substrate", {"protrusion_coefficient": 2500.0}),
    ("protrusion eta_a = 25000 pN (x100)", "single_substrate", {"protrusion_coefficient": 25000.0}),
    ("chamber h = 3.2 um (just above 1.5 eps)", "chamber", {"chamber_height_um": 3.2}),
    ("chamber h = 3 um (= 1.5 eps)", "chamber", {"chamber_height_um": 3.0}),
    ("chamber h = 4 um", "chamber", {"chamber_height_um": 4.0}),
    ("dt = 5e-2 s (2.5x standard)", "single_substrate", {"dt_s": 5e-2}),
    ("dt = 0.1 s (5x standard)", "single_substrate", {"dt_s": 0.1}),
    ("dt = 0.2 s (10x standard)", "single_substrate", {"dt_s": 0.2}),
    ("explicit phi, dt = 5e-2 s", "single_substrate", {"phase_field_scheme": "explicit", "dt_s": 5e-2}),
    ("negative viscosity", "single_substrate", {"viscosity_pN_s_per_um": -1.0}),
    ("interface narrower than 2 cells (eps = 0.5)", "single_substrate", {"interface_width_um": 0.5}),
]


def run_case(scene: str, sets: dict, *, preset: str = "standard", max_time_s: float = T_CASE_S) -> dict:
    """Run one case; the outcome is ran / stopped / refused (or crashed, a bug)."""
    t0 = time.perf_counter()
    row = {"outcome": "", "message": "", "speed_um_per_s": float("nan"),
           "effective_height_um": float("nan"), "sim_time_s": 0.0}
    try:
        sc = build_scene(scene, preset_name=preset, sets={"max_time_s": max_time_s, **sets})
    except CellwetError as exc:
        row.update(outcome="refused", message=str(exc))
    else:
        try:
            _, state, _, s = run_scene(sc)
            row.update(outcome="ran", message="steady" if s["steady"] else "time limit",
                       speed_um_per_s=s["speed_um_per_s"], effective_height_um=s["effective_height_um"],
                       sim_time_s=state.t_s)
        except SimulationError as exc:
            row.update(outcome="stopped", message=str(exc))
        except CellwetError as exc:
            row.update(outcome="refused", message=str(exc))
        except Exception as exc:  # noqa: BLE001 - recorded as a bug, not hidden
            row.update(outcome="crashed", message=f"{type(exc).__name__}: {exc}")
    row["wall_s"] = time.perf_counter() - t0
    return row


@releases_out_dirs
def run_extremes(out: str | Path, *, force: bool = False, max_time_s: float = T_CASE_S) -> dict:
    outp = prepare_out_dir(out, force=force)
    rows = []
    for case, scene, sets in CASES:
        r = run_case(scene, sets, max_time_s=max_time_s)
        rows.append({"case": case, "scene": scene, "sets": ", ".join(f"{k}={v}" for k, v in sets.items()), **r})
        print(f"{case}: {r['outcome']} ({r['wall_s']:.1f} s) {r['message'][:120]}", flush=True)
    df = pd.DataFrame(rows)
    write_csv(outp / "extremes.csv", df)
    table = markdown_table(df, {"case": "{case}", "outcome": "{outcome}", "message": "{message}",
                                "speed (um/s)": "{speed_um_per_s:.4g}", "H_eff (um)": "{effective_height_um:.3g}",
                                "simulated (s)": "{sim_time_s:.0f}", "wall (s)": "{wall_s:.1f}"})
    atomic_write_text(outp / "extremes.md", f"# Stability at the extremes (standard preset, up to "
                      f"{max_time_s:g} s simulated)\n\n{table}\n")
    write_json(outp / "run.json", provenance(command="bench --suite extremes", max_time_s=max_time_s))
    return {"table": table, "frame": df}
