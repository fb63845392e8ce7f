"""How many maps settle the travelling-wave solve's velocity start, and how long an approach pays
(docs/continuation.md, "Cost"):

    python3 docs/investigations/2026-12-24-settling-maps.py settle K [K ...]
    python3 docs/investigations/2026-12-24-settling-maps.py approach K APPROACH_S [APPROACH_S ...]
    python3 docs/investigations/2026-12-24-settling-maps.py neighbour A_FROM A_TO APPROACH_S [...]

``settle``: at ``standard``, one substrate at A = 10, 20, 40 pN and the 6 um chamber, each
time-stepped from its start to the steady rule (``run_scene``), then
:func:`cellwet.sim.newton.solve_travelling_wave` after a 60 s approach with ``settle_maps = K``
for each K given (no fallback): the speed against the time-stepped one, Newton steps, maps.
``approach``: one substrate, A = 20 pN, K settling maps, after each approach given; the model time
all told (approach, counting period, maps) against the time-stepped run's 216 s.
``neighbour``: continuation and Newton together. One substrate at A = A_FROM time-stepped to its
steady state; then at A = A_TO time-stepped from the cap and from that state (``run_scene``), and
Newton from that state after each approach given (the approach time-steps at A_TO).
"""

import sys
import time

from cellwet.sim.newton import solve_travelling_wave
from cellwet.sim.results import run_scene
from cellwet.sim.scene import build_scene

CASES = (("single_substrate", {"adhesion_pN": 10.0}), ("single_substrate", {"adhesion_pN": 20.0}),
         ("single_substrate", {"adhesion_pN": 40.0}), ("chamber", {"chamber_height_um": 6.0}))


def _solve(sc, approach_s: float, k: int) -> str:
    t = time.perf_counter()
    out = solve_travelling_wave(sc, approach_s=approach_s, settle_maps=k, fallback=False)
    model_s = out["approach_s"] + out["map_evaluations"] * out["period_s"]
    wall = time.perf_counter() - t
    return (f"{out['speed_um_per_s']:.6f} um/s, converged {out['converged']}, {out['newton_iterations']} Newton "
            f"steps, {out['map_evaluations']} maps, {model_s:.0f} s of model time, {wall:.1f} s wall")


def settle(ks) -> None:
    for name, sets in CASES:
        sc = build_scene(name, preset_name="standard", sets=sets)
        t = time.perf_counter()
        _m, _st, _rec, summary = run_scene(sc)
        ref = summary["speed_um_per_s"]
        print(f"{name} {sets}: time-stepped {ref:.6f} um/s (steady {summary['steady']} at "
              f"{summary['sim_time_s']:.1f} s, {time.perf_counter() - t:.1f} s wall)", flush=True)
        for k in ks:
            line = _solve(sc, 60.0, k)
            v = float(line.split(" ")[0])
            print(f"  settle_maps {k}: {line} ({100 * (v / ref - 1):+.3f}%)", flush=True)


def approach(k: int, approaches) -> None:
    sc = build_scene("single_substrate", preset_name="standard", sets={"adhesion_pN": 20.0})
    for a in approaches:
        print(f"approach {a:g} s, settle_maps {k}: {_solve(sc, a, k)}", flush=True)


def neighbour(a_from: float, a_to: float, approaches) -> None:
    src = build_scene("single_substrate", preset_name="standard", sets={"adhesion_pN": a_from})
    _m, start, _rec, s0 = run_scene(src)
    print(f"A = {a_from:g} pN: {s0['speed_um_per_s']:.6f} um/s, steady {s0['steady']} at {s0['sim_time_s']:.1f} s",
          flush=True)
    sc = build_scene("single_substrate", preset_name="standard", sets={"adhesion_pN": a_to})
    for label, st in (("the cap", None), (f"the A = {a_from:g} pN state", start)):
        t = time.perf_counter()
        _m, _st, _rec, summary = run_scene(sc, None if st is None else st.copy())
        print(f"A = {a_to:g} pN time-stepped from {label}: {summary['speed_um_per_s']:.6f} um/s, steady "
              f"{summary['steady']} at {summary['sim_time_s']:.1f} s, {time.perf_counter() - t:.1f} s wall", flush=True)
    for a in approaches:
        t = time.perf_counter()
        out = solve_travelling_wave(sc, approach_s=a, start=start, fallback=False)
        model_s = out["approach_s"] + out["map_evaluations"] * out["period_s"]
        print(f"newton from the A = {a_from:g} pN state after {a:g} s: {out['speed_um_per_s']:.6f} um/s, converged "
              f"{out['converged']}, {out['newton_iterations']} Newton steps, {out['map_evaluations']} maps, "
              f"{model_s:.0f} s of model time, {time.perf_counter() - t:.1f} s wall", flush=True)


if __name__ == "__main__":
    if sys.argv[1] == "settle":
        settle([int(a) for a in sys.argv[2:]])
    elif sys.argv[1] == "neighbour":
        neighbour(float(sys.argv[2]), float(sys.argv[3]), [float(a) for a in sys.argv[4:]])
    else:
        approach(int(sys.argv[2]), [float(a) for a in sys.argv[3:]])
