"""`cellwet bench --suite fit`: the command line reaches the suite with its options (the suite's
runs are not made here: the bench itself is the measurement, docs/fit.md "Speed")."""

import numpy as np

from cellwet.cli import main


def test_the_fit_suite_is_wired_with_quick_and_jobs(tmp_path, monkeypatch, capsys):
    import cellwet.bench.fit as bf

    seen = {}

    def fake(out, *, quick, jobs, force):
        seen.update(out=out, quick=quick, jobs=jobs, force=force)
        return {"table": "| phase |", "targets": ["cold 1.0 s against 300 s: met"]}

    monkeypatch.setattr(bf, "run_fit_bench", fake)
    assert main(["bench", "--suite", "fit", "--quick", "--jobs", "3", "--out", str(tmp_path / "b")]) == 0
    assert seen == dict(out=str(tmp_path / "b"), quick=True, jobs=3, force=False)
    assert "against 300 s" in capsys.readouterr().out
    assert main(["bench", "--suite", "fit", "--window-s", "5", "--out", str(tmp_path / "c")]) == 2
    assert "--window-s: only for --suite sim" in capsys.readouterr().err


def test_the_bench_data_follow_the_committed_model_table():
    from cellwet.bench.fit import table_cells
    from cellwet.fit.likelihood import condition_data

    cells = table_cells(np.random.default_rng(2019))
    data, excluded = condition_data(cells, ["vx_um_per_s", "contact_ratio_bottom_over_top"])
    assert len(data) == 12 and not excluded and set(data["n_days"]) == {3}
    v = data[(data["observable"] == "vx_um_per_s") & (data["chamber_height_um"] == 5.0)
              & (data["bottom_coating"] == "PEG")].iloc[0]
    assert abs(v["mean"] / 0.07761 - 1) < 0.15  # about the table's 0.07761 um/s
