"""The sweep runner on tiny runs: cache and resume, failed runs as results, a Dask cluster, the
Eq. 6 prediction each result carries."""

import pytest

from cellwet import CellwetError
from cellwet.sim import sweep
from cellwet.sim.sweep import run_sweep, spec


def test_sweep_caches_and_resumes(tmp_path):
    specs = [spec("single_substrate", "draft", {"adhesion_pN": a}, adhesion_pN=a, max_time_s=2.0)
             for a in (10.0, 20.0)]
    r1 = run_sweep(specs, tmp_path, jobs=1, progress=False)
    assert [r["adhesion_pN"] for r in r1] == [10.0, 20.0]
    assert len(list(tmp_path.glob("*.json"))) == 2
    # a repeated sweep reads the cache: same numbers, no new files, no run
    r2 = run_sweep(specs, tmp_path, jobs=1, progress=False)
    assert [r["speed_um_per_s"] for r in r2] == [r["speed_um_per_s"] for r in r1]
    assert [r["wall_s"] for r in r2] == [r["wall_s"] for r in r1]
    # a different setting is a different run
    other = spec("single_substrate", "draft", {}, adhesion_pN=10.0, max_time_s=3.0)
    assert other.key() != specs[0].key()


def test_failed_runs_are_results_not_crashes(tmp_path):
    s = spec("single_substrate", "draft", {"case": "unstable"}, dt_s=2.0, max_time_s=50.0)
    r = run_sweep([s], tmp_path, progress=False)[0]
    assert "blew up" in r["error"] or "unstable" in r["error"]


def test_sweep_on_a_dask_cluster_matches_the_local_run(tmp_path):
    distributed = pytest.importorskip("distributed")
    specs = [spec("static_wetting", "draft", {"a": a}, adhesion_pN=a, max_time_s=2.0) for a in (15.0, 25.0)]
    local = run_sweep(specs, tmp_path / "local", progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        remote = run_sweep(specs, tmp_path / "dask", progress=False, scheduler=client)
    for a, b in zip(local, remote):
        assert a["contact_angle_deg"] == pytest.approx(b["contact_angle_deg"], rel=1e-12)
    assert len(list((tmp_path / "dask").glob("*.json"))) == 2


def test_unreachable_scheduler_is_one_clear_error(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")

    class QuickClient(distributed.Client):
        """The real client and connection attempt, with 0.5 s instead of the 10 s wait."""

        def __init__(self, address=None, *args, timeout=None, **kw):
            super().__init__(address, *args, timeout="0.5s", **kw)

    monkeypatch.setattr(distributed, "Client", QuickClient)
    specs = [spec("static_wetting", "draft", {}, max_time_s=1.0)]
    with pytest.raises(CellwetError, match="--scheduler"):
        run_sweep(specs, tmp_path / "c", progress=False, scheduler="tcp://127.0.0.1:1")


def test_sweep_result_carries_the_eq6_prediction_and_contact_ratio(tmp_path):
    r = run_sweep([spec("chamber", "draft", {}, max_time_s=4.0)], tmp_path, progress=False)[0]
    assert r["lambda_beta_pN"] > 0 and r["predicted_speed_um_per_s"] > 0
    assert r["contact_ratio_bottom_over_top"] == pytest.approx(
        r["contact_length_bottom_um"] / r["contact_length_top_um"])


def test_cache_key_follows_the_simulator_source_not_a_revision_number(tmp_path, monkeypatch):
    import cellwet.sim.sweep as sweep

    s = spec("single_substrate", "draft", adhesion_pN=20.0)
    before = s.key()
    monkeypatch.setattr(sweep, "_CODE_HASH", "another-simulator")
    assert s.key() != before
    assert len(sweep.model_code_hash()) == 16


def test_sweep_starts_the_costliest_runs_first_and_returns_them_in_spec_order(tmp_path, monkeypatch):
    # longest-processing-time order: a bound of nx ny max_time_s / dt_s per run
    started = []

    def fake(s):
        started.append(dict(s.sets)["max_time_s"])
        return {"speed_um_per_s": dict(s.sets)["max_time_s"], "steady": True, "error": ""}

    monkeypatch.setattr(sweep, "_execute", fake)
    specs = [spec("single_substrate", "draft", {"i": i}, max_time_s=t) for i, t in enumerate((10.0, 40.0, 20.0))]
    assert [specs[i].cost_bound() for i in range(3)] == [80 * 64 * t / 0.04 for t in (10.0, 40.0, 20.0)]
    out = run_sweep(specs, tmp_path, jobs=1, progress=False)
    assert started == [40.0, 20.0, 10.0]
    assert [r["speed_um_per_s"] for r in out] == [10.0, 40.0, 20.0]
    assert [r["i"] for r in out] == [0, 1, 2]


# ------------------------------------------------------------------ cache entries are checked (issue 29)
def _same_run(a: dict, b: dict) -> bool:
    import json
    strip = lambda r: json.dumps({k: v for k, v in r.items() if k != "wall_s"}, sort_keys=True)  # noqa: E731
    return strip(a) == strip(b)


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """One tiny run's spec, its fresh result (as read back from its cache) and its valid entry."""
    import json
    s = spec("single_substrate", "draft", {"tag": 1}, adhesion_pN=20.0, max_time_s=1.0)
    d = tmp_path_factory.mktemp("fresh")
    run_sweep([s], d, progress=False)
    text = (d / f"{s.key()}.json").read_text()
    return s, run_sweep([s], d, progress=False)[0], json.loads(text)


def _bad_entries(key, entry):
    import json
    result = {k: v for k, v in entry.items() if not k.startswith("cache_")}
    edited = dict(entry, speed_um_per_s=entry["speed_um_per_s"] * 10)
    return [
        ("{}", "no checksum"),
        ('{"error": 5, "steady": "x"}', "no checksum"),
        ("", "is corrupt"),
        ("   \n", "is corrupt"),
        ("[1, 2]", "not a JSON object"),
        (json.dumps(edited), "checksum does not match"),
        (json.dumps(result), "no checksum (an entry of a cellwet older"),  # an old entry
        (json.dumps(sweep.cache_entry("0" * 20, result)), "checksum does not match"),  # another run's
        (json.dumps(sweep.cache_entry(key, {"error": 5, "steady": "x"})), "key 'error' is 5 (expected a string)"),
        (json.dumps(sweep.cache_entry(key, {"error": "", "steady": True, "wall_s": 1.0})),
         "key 'speed_um_per_s' missing"),
        (json.dumps(sweep.cache_entry(key, {"error": "boom", "steady": True, "wall_s": 1.0})), "marked steady"),
        (json.dumps(dict(entry, cache_format=1)), "cache format 1 (expected 2)"),
    ]


def test_a_bad_cache_entry_is_named_and_recomputed(fresh, tmp_path):
    """The fuzz findings: `{}` was a finished run (an empty row; a claim failing with "angle nan
    deg"), `{"error": 5, "steady": "x"}` a stopped one, an edited value was used. Each bad entry
    is named on the progress stream with why, and the run is recomputed: the result equals a fresh
    run's, and the entry written in its place is valid."""
    import io
    import json
    s, want, entry = fresh
    f = tmp_path / f"{s.key()}.json"
    for text, why in _bad_entries(s.key(), entry):
        f.write_text(text)
        stream = io.StringIO()
        got = run_sweep([s], tmp_path, progress=False, stream=stream)[0]
        lines = stream.getvalue().strip().splitlines()
        assert len(lines) == 1 and str(f) in lines[0] and why in lines[0] and "recomputed" in lines[0], (text, lines)
        assert _same_run(got, want), text
        assert sweep.entry_problem(s.key(), json.loads(f.read_text())) is None


def test_a_valid_cache_entry_is_used_as_it_is(fresh, tmp_path):
    import io
    import json
    s, want, entry = fresh
    (tmp_path / f"{s.key()}.json").write_text(json.dumps(entry))
    stream = io.StringIO()
    got = run_sweep([s], tmp_path, progress=True, stream=stream)[0]
    assert "1 cached, 0 to run" in stream.getvalue() and "not a valid entry" not in stream.getvalue()
    assert got["wall_s"] == want["wall_s"] and _same_run(got, want)
    assert not any(k.startswith("cache_") for k in got)  # the checksum is not a table label


def test_a_failed_run_is_cached_with_its_checksum(tmp_path):
    s = spec("single_substrate", "draft", {"case": "unstable"}, dt_s=2.0, max_time_s=50.0)
    first = run_sweep([s], tmp_path, progress=False)[0]
    import json
    assert sweep.entry_problem(s.key(), json.loads((tmp_path / f"{s.key()}.json").read_text())) is None
    again = run_sweep([s], tmp_path, progress=False)[0]
    assert again["error"] == first["error"] and again["steady"] is False
