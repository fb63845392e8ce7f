"""The steady rule's speed floor (2026-12-24-steady-speed-floor.md): the three runs of Fig. 3's
continuation point and the one-substrate A = 20 pN run at `standard`, with the floor of
:class:`cellwet.sim.run.SteadyState` set to FLOOR um/s (2e-4 in cellwet until the eighth stop, 2e-5 since;
now also ``--set steady_speed_floor_um_per_s=FLOOR``).

    python3 docs/investigations/2026-12-24-steady-speed-floor.py FLOOR
    python3 docs/investigations/2026-12-24-steady-speed-floor.py creep
    python3 docs/investigations/2026-12-24-steady-speed-floor.py compare OLD NEW

FLOOR: the 6 um chamber (cold), the 8 um chamber cold and continued from the 6 um state, and the
one-substrate run: each one's steady speed and the model time at which the rule held. ``creep``:
the 8 um chamber continued from the 6 um state with the rule off for 300 s, its speed over each
10 s window (one face-sweep period). ``compare OLD NEW``: two ``cellwet reproduce all`` folders (e.g.
``--set steady_speed_floor_um_per_s=2e-4`` and the default), every run whose speed or model time
differs, the model time summed.
"""

import sys

import cellwet.sim.run as run_module
from cellwet.bench.simulator import run_scene
from cellwet.sim.continuation import start_state
from cellwet.sim.scene import build_scene


def main(floor: float) -> None:
    init = run_module.SteadyState.__init__

    def patched(self, *a, **k):
        k["speed_floor_um_per_s"] = floor
        init(self, *a, **k)

    run_module.SteadyState.__init__ = patched  # a patch of this process only
    src = build_scene("chamber", preset_name="standard", sets={"chamber_height_um": 6.0})
    _, s6, _, a = run_scene(src)
    print(f"floor {floor:g}: 6 um cold {a['speed_um_per_s']:.7f} um/s at {a['sim_time_s']:.1f} s")
    dst = build_scene("chamber", preset_name="standard", sets={"chamber_height_um": 8.0})
    _, _, _, cold = run_scene(dst)
    st = start_state(s6.phi, src_scene=src, dst_scene=dst, sweep_step=s6.sweep_step, ux=s6.ux, uy=s6.uy)
    _, _, _, warm = run_scene(dst, st)
    print(f"floor {floor:g}: 8 um cold {cold['speed_um_per_s']:.7f} um/s at {cold['sim_time_s']:.1f} s; "
          f"continued {warm['speed_um_per_s']:.7f} at {warm['sim_time_s']:.1f} s "
          f"({100 * (warm['speed_um_per_s'] / cold['speed_um_per_s'] - 1):+.3f}%)")
    one = build_scene("single_substrate", preset_name="standard", sets={"adhesion_pN": 20.0})
    _, _, _, s1 = run_scene(one)
    print(f"floor {floor:g}: one substrate A = 20 pN {s1['speed_um_per_s']:.7f} um/s at {s1['sim_time_s']:.1f} s")


def creep() -> None:
    from cellwet.sim.run import window_speed

    src = build_scene("chamber", preset_name="standard", sets={"chamber_height_um": 6.0})
    _, s6, _, _ = run_scene(src)
    dst = build_scene("chamber", preset_name="standard",
                      sets={"chamber_height_um": 8.0, "steady_window_s": 2000.0, "max_time_s": 300.0})
    st = start_state(s6.phi, src_scene=src, dst_scene=dst, sweep_step=s6.sweep_step, ux=s6.ux, uy=s6.uy)
    _, state, rec, _ = run_scene(dst, st)
    for t in range(10, int(state.t_s) + 1, 10):
        print(f"{t:4d} s: speed over the last 10 s {window_speed(rec.samples, t - 10, t):.6f} um/s")


def compare(old: str, new: str) -> None:
    import pandas as pd

    figures = ["fig2", "fig3", "fig4", "s2", "s3", "s4", "s6", "s7", "s8", "s12"]
    rows = []
    for f in figures:
        a, b = pd.read_csv(f"{old}/{f}.csv"), pd.read_csv(f"{new}/{f}.csv")
        for i in range(len(a)):
            va, vb = float(a.speed_um_per_s[i]), float(b.speed_um_per_s[i])
            rows.append({"figure": f, "row": i, "old_um_per_s": va, "new_um_per_s": vb,
                         "change_pct": 100 * (vb / va - 1) if abs(va) > 1e-9 else float("nan"),
                         "old_model_s": a.sim_time_s[i], "new_model_s": b.sim_time_s[i],
                         "steady": f"{a.steady[i]}/{b.steady[i]}"})
    d = pd.DataFrame(rows)
    moved = d[(d.change_pct.abs() > 1e-6) | (d.old_model_s != d.new_model_s)]
    print(f"{len(d)} runs; {len(moved)} with another speed or model time")
    print(moved.to_string(index=False))
    print(f"model time summed: {d.old_model_s.sum():.1f} s -> {d.new_model_s.sum():.1f} s")


if __name__ == "__main__":
    if len(sys.argv) != (4 if sys.argv[1:2] == ["compare"] else 2):
        sys.exit(__doc__)
    if sys.argv[1] == "compare":
        compare(sys.argv[2], sys.argv[3])
    else:
        creep() if sys.argv[1] == "creep" else main(float(sys.argv[1]))
