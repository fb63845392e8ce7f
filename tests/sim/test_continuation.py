"""Continuation in the sweep runner (cellwet.sim.continuation, run_sweep(continuation=True)): who
is whose neighbour, the order, phi carried onto another grid and box, and a continued sweep's
records; the three figure points against cold runs (`-m slow`; `cellwet bench --suite continuation`)."""

import json

import numpy as np
import pytest

from cellwet import CellwetError
from cellwet.sim.continuation import (continuation_plan, map_phi, neighbour_key, parameter_distance,
                                      start_state)
from cellwet.sim.model import CellModel
from cellwet.sim.scene import build_scene
from cellwet.bench.simulator import CONTINUATION_CASES
from cellwet.sim.sweep import run_sweep, spec


def test_neighbours_differ_in_one_numeric_physical_key():
    a = ("chamber", "standard", {"adhesion_pN": 30.0, "chamber_height_um": 6.0})
    assert neighbour_key(a, ("chamber", "standard", {"adhesion_pN": 40.0, "chamber_height_um": 6.0})) == "adhesion_pN"
    assert neighbour_key(a, ("chamber", "standard", {"adhesion_pN": 30.0, "chamber_height_um": 8.0})) \
        == "chamber_height_um"
    assert neighbour_key(a, ("chamber", "standard", {"adhesion_pN": 40.0, "chamber_height_um": 8.0})) is None
    assert neighbour_key(a, ("chamber", "draft", {"adhesion_pN": 40.0, "chamber_height_um": 6.0})) is None
    assert neighbour_key(a, ("single_substrate", "standard", {"adhesion_pN": 40.0})) is None
    # a numerics key, a string key or a key set on one side only is no continuation
    assert neighbour_key(("s", "p", {"max_time_s": 1.0}), ("s", "p", {"max_time_s": 2.0})) is None
    assert neighbour_key(("s", "p", {"friction_law": "linear"}), ("s", "p", {"friction_law": "exponential"})) is None
    assert neighbour_key(("s", "p", {}), ("s", "p", {"adhesion_pN": 20.0})) is None
    assert parameter_distance(1.0, 10.0) == pytest.approx(parameter_distance(100.0, 1000.0))
    assert parameter_distance(0.0, 0.5) == pytest.approx(1.0)


def test_plan_walks_a_line_end_to_end_and_a_map_row_by_row():
    line = [("s", "p", {"adhesion_pN": a}) for a in (30.0, 10.0, 40.0, 20.0)]
    plan = continuation_plan(line)
    assert [line[i][2]["adhesion_pN"] for i, _ in plan] == [10.0, 20.0, 30.0, 40.0]
    assert [None if j is None else line[j][2]["adhesion_pN"] for _, j in plan] == [None, 10.0, 20.0, 30.0]
    grid = [("s", "p", {"adhesion_pN": a, "friction_Pa_s_per_um": xi}) for a in (10.0, 20.0) for xi in (1.0, 10.0)]
    plan = continuation_plan(grid)
    roots = [i for i, j in plan if j is None]
    assert len(roots) == 1 and all(neighbour_key(grid[i], grid[j]) for i, j in plan if j is not None)
    # unrelated runs are roots of their own
    assert [j for _, j in continuation_plan([("a", "p", {}), ("b", "p", {})])] == [None, None]


def _cell(n, y0, y1, x0, x1):
    x = (np.arange(n.nx) + 0.5) * n.domain_x_um / n.nx
    y = np.arange(n.ny) * n.domain_y_um / n.ny
    box = lambda v, a, b: 0.5 * (np.tanh(v - a) - np.tanh(v - b))  # noqa: E731
    return box(y, y0, y1)[:, None] * box(x, x0, x1)[None, :]


def test_map_phi_keeps_the_area_into_a_taller_chamber_and_the_array_where_nothing_changes():
    a = build_scene("chamber", preset_name="draft", sets={"chamber_height_um": 6.0})
    b = build_scene("chamber", preset_name="draft", sets={"chamber_height_um": 8.0})
    na, nb = a.numerics, b.numerics
    assert (na.ny, na.domain_y_um) != (nb.ny, nb.domain_y_um)
    ya, yb = 0.5 * (na.domain_y_um - 6.0), 0.5 * (nb.domain_y_um - 8.0)
    phi = _cell(na, ya, ya + 6.0, 15.0, 35.0)  # filling the chamber, 20 um long
    out = map_phi(phi, src_params=a.params, src_numerics=na, dst_params=b.params, dst_numerics=nb)
    assert out.shape == (nb.ny, nb.nx) and out.min() >= 0.0 and out.max() <= 1.0
    area = lambda f, n: f.sum() * n.domain_x_um * n.domain_y_um / (n.nx * n.ny)  # noqa: E731
    assert area(out, nb) == pytest.approx(area(phi, na), rel=0.02)
    y = np.arange(nb.ny) * nb.domain_y_um / nb.ny
    rows = y[out.max(axis=1) > 0.5]
    assert rows.min() == pytest.approx(yb, abs=0.6) and rows.max() == pytest.approx(yb + 8.0, abs=0.6)
    same = map_phi(phi, src_params=a.params, src_numerics=na, dst_params=a.params, dst_numerics=na)
    assert np.array_equal(same, phi) and same is not phi
    single = build_scene("single_substrate", preset_name="draft")
    with pytest.raises(CellwetError, match="continuation"):
        map_phi(np.zeros((single.numerics.ny, single.numerics.nx)), src_params=single.params,
                src_numerics=single.numerics, dst_params=b.params, dst_numerics=nb)


def test_start_state_keeps_fields_on_the_same_grid_and_maps_them_elsewhere():
    a = build_scene("single_substrate", preset_name="draft", sets={"adhesion_pN": 20.0})
    b = build_scene("single_substrate", preset_name="draft", sets={"adhesion_pN": 30.0})
    m = CellModel(a.params, a.numerics)
    s0 = m.initial_state()
    ux = np.full_like(s0.phi, 0.1)
    st = start_state(s0.phi, src_scene=a, dst_scene=b, sweep_step=7, ux=ux, uy=0 * ux)
    assert np.array_equal(st.phi, s0.phi) and st.sweep_step == 7 and np.array_equal(st.ux, ux) and st.t_s == 0
    # another box height: phi follows the face, the velocity and the sweep start afresh
    c = build_scene("single_substrate", preset_name="draft", sets={"domain_y_um": 30.0})
    st = start_state(s0.phi, src_scene=a, dst_scene=c, sweep_step=0, ux=ux, uy=0 * ux)
    mc = CellModel(c.params, c.numerics)
    assert st.phi.shape == mc.grid.shape and not st.ux.any() and st.sweep_step == 0
    assert mc.grid.integrate(st.phi) == pytest.approx(m.grid.integrate(s0.phi), rel=1e-3)


# runs that settle in a few seconds (a loose rule, no sweep) so that a neighbour is steady
QUICK = dict(face_sweep_period_s=0.0, steady_window_s=2.0, steady_tol=0.5, steady_shape_tol=0.5, max_time_s=8.0)


def test_continued_sweep_records_its_start_keeps_the_key_and_resumes(tmp_path):
    specs = [spec("static_wetting", "draft", {"a": a}, adhesion_pN=a, **QUICK) for a in (25.0, 15.0, 20.0)]
    keys = [s.key() for s in specs]
    r = run_sweep(specs, tmp_path, progress=False, continuation=True)
    assert [x["a"] for x in r] == [25.0, 15.0, 20.0]
    assert all(x["steady"] and not x["error"] for x in r)
    by_a = {x["a"]: x for x in r}
    # walked from the lowest value up: 15 cold, 20 from 15, 25 from 20
    assert by_a[15.0]["started_from"] == "cold"
    assert by_a[20.0]["started_from"] == keys[1] and by_a[25.0]["started_from"] == keys[2]
    assert sorted(p.stem for p in tmp_path.glob("*.json")) == sorted(keys)  # the cold runs' keys
    assert sorted(p.stem for p in (tmp_path / "states").glob("*.npz")) == sorted(keys)
    assert json.loads((tmp_path / f"{keys[0]}.json").read_text())["started_from"] == keys[2]
    # from the cache: nothing run again
    again = run_sweep(specs, tmp_path, progress=False, continuation=True)
    assert [x["wall_s"] for x in again] == [x["wall_s"] for x in r]
    # a neighbour cached by a cold sweep has no state kept: the new point starts cold
    cold = tmp_path / "cold"
    run_sweep(specs[1:2], cold, progress=False)
    got = run_sweep(specs[1:3], cold, progress=False, continuation=True)
    assert got[1]["started_from"] == "cold" and "started_from" not in got[0]
    with pytest.raises(CellwetError, match="continuation"):
        run_sweep(specs, tmp_path / "x", progress=False, continuation=True, scheduler="tcp://127.0.0.1:1")


def test_a_continued_run_that_stops_short_of_a_steady_state_is_not_cached_under_the_cold_key(tmp_path, monkeypatch):
    from dataclasses import replace

    import cellwet.sim.sweep as sweep

    real = sweep._execute

    def short_when_continued(s, start=None, *, keep_state=False):
        # a continued run that stops at its time limit (1.5 s, under the 2 s steady window) before
        # it settles: its result depends on where it started
        if start is not None:
            s = replace(s, sets=tuple(sorted({**dict(s.sets), "max_time_s": 1.5}.items())))
        return real(s, start, keep_state=keep_state)

    monkeypatch.setattr(sweep, "_execute", short_when_continued)
    specs = [spec("static_wetting", "draft", {"a": a}, adhesion_pN=a, **QUICK) for a in (15.0, 20.0)]
    keys = [s.key() for s in specs]
    r = run_sweep(specs, tmp_path, progress=False, continuation=True)
    assert r[0]["started_from"] == "cold" and r[0]["steady"]
    # the continued 20 pN run was not steady: run again cold, and that is what the cold key holds
    assert r[1]["started_from"] == "cold" and r[1]["steady"] and not r[1]["error"]
    assert f"from {keys[0]} it reached no steady state by its time limit" in r[1]["continuation_note"]
    cached = json.loads((tmp_path / f"{keys[1]}.json").read_text())
    assert cached["started_from"] == "cold" and cached["steady"]
    # a sweep without continuation is served the cold run's result
    monkeypatch.undo()
    cold = run_sweep(specs[1:], tmp_path / "cold", progress=False)[0]
    again = run_sweep(specs[1:], tmp_path, progress=False)[0]
    assert again["wall_s"] == r[1]["wall_s"]  # from the cache
    for k in ("speed_um_per_s", "effective_height_um", "sim_time_s"):
        assert again[k] == pytest.approx(cold[k], rel=1e-9, abs=1e-12), k


def test_a_continued_sweep_on_one_process_caches_each_run_before_it_starts_the_next(tmp_path, monkeypatch):
    """A killed sweep keeps what it finished: each run's result is in the cache (and counted) before
    the next run starts, the roots of independent lines included (they used to run one after
    another first, cached only once all had finished)."""
    import cellwet.sim.sweep as sweep

    real = sweep._execute
    seen = []

    def recording(s, start=None, *, keep_state=False):
        seen.append(sorted(p.stem for p in tmp_path.glob("*.json")))
        return real(s, start, keep_state=keep_state)

    monkeypatch.setattr(sweep, "_execute", recording)
    # two lines (max_time_s, a numerics key, is no continuation): 15 -> 20 at 8 s, and 15 at 6 s
    specs = [spec("static_wetting", "draft", {"a": a}, adhesion_pN=a, **{**QUICK, "max_time_s": t})
             for a, t in ((15.0, 8.0), (20.0, 8.0), (15.0, 6.0))]
    r = run_sweep(specs, tmp_path, progress=False, continuation=True)
    assert [x["started_from"] for x in r] == ["cold", specs[0].key(), "cold"]
    assert [len(files) for files in seen] == [0, 1, 2]


@pytest.mark.slow  # six standard runs to their steady states, about 1 min on one core
@pytest.mark.parametrize("case", [
    CONTINUATION_CASES[0],
    pytest.param(CONTINUATION_CASES[1], marks=pytest.mark.xfail(
        strict=True, reason="measured 2026-12-24 (docs/continuation.md): from the 6 um state the 8 um run stops "
        "0.27% below the cold one (0.0293472 against 0.0294264 um/s; 0.37% under the floor 2e-4 of earlier "
        "releases), beyond the steady rule's 0.2%; run on to 600 s the two stay 0.08% apart")),
    CONTINUATION_CASES[2],
], ids=["fig2-A20-to-30", "fig3-h6-to-8", "fig3d-bottom30-to-40"])
def test_a_figure_point_continued_from_its_neighbour_gives_the_cold_answer(tmp_path, case):
    from cellwet.bench.simulator import run_continuation_study

    df = run_continuation_study(tmp_path / "c", cases=(case,))["frame"]
    cold, warm = df.iloc[0], df.iloc[1]
    assert cold.steady and warm.steady and cold.steady_kind == warm.steady_kind
    assert warm.speed_um_per_s == pytest.approx(cold.speed_um_per_s, rel=2e-3)  # standard's steady_tol
    assert bool(warm.same_answer)
