"""`cellwet reproduce all --preset standard --jobs 2` with every run from the cap in two stages
(cellwet.sim.accelerate.run_two_stage, the approach at 2 dt; a patch of this process and its
forked workers only), for 2026-12-24-two-stage-reproduce.md:

    python3 docs/investigations/2026-12-24-two-stage-reproduce.py OUT

Compare OUT with `cellwet reproduce all --jobs 2 --out BASE` run just before or after it.
"""

import sys
import time

import cellwet.sim.sweep as sweep
from cellwet import CellwetError
from cellwet.sim.accelerate import run_two_stage
from cellwet.sim.results import summarise
from cellwet.sim.run import SimulationError

orig = sweep.run_scene


def two(scene, start=None, *, fft=None):
    if start is not None:
        return orig(scene, start)
    try:
        model, state, record, info = run_two_stage(scene.params, scene.numerics)
    except (CellwetError, SimulationError) as exc:
        print("fallback:", scene.name, exc, file=sys.stderr, flush=True)
        return orig(scene)
    record.wall_s = info["wall_s"]
    s = summarise(model, state, record, scene)
    s["coarse_sim_time_s"] = info["coarse_sim_time_s"]
    s["coarse_steady"] = info["coarse_steady"]
    return model, state, record, s


if __name__ == "__main__":
    sweep.run_scene = two
    from cellwet.paper.reproduce import reproduce

    t0 = time.perf_counter()
    res = reproduce(["all"], out=sys.argv[1], preset="standard", jobs=2)
    print("wall", time.perf_counter() - t0, "holds", sum(c["holds"] for c in res["claims"]), "of", len(res["claims"]))
