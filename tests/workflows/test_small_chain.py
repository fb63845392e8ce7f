"""The default tier's end-to-end run: every layer once, through the command line, on a tiny case.

model stage (one 2 s draft chamber run per condition) -> synth rendered from those runs (a
2-height x 2-coating experiment, 2 days, 12 frames) -> ``cellwet analyze`` (segmentation, tracking,
contact areas, z-profiles, statistics, report) -> model predictions from the same runs ->
``cellwet compare``. The bundled experiment and the demo: ``-m e2e``."""

import json

import pandas as pd

from cellwet.cli import main
from cellwet.outputs import write_csv
from cellwet.synth.experiment import SynthConfig, write_experiment
from cellwet.synth.model_stage import run_model_stage
from cellwet.workflows.predictions import predictions_table

TINY = SynthConfig(heights_um=(5.0, 10.0), coatings=("PDMS", "PEG"), lengths_um=(120.0,), days=2,
                   cells_per_chamber=6, n_frames=12, frame_interval_s=7.5, confocal_cells=3, confocal_time_points=1)


def test_synth_analyze_predict_compare_end_to_end(tmp_path, capsys):
    model, runs = run_model_stage(TINY.heights_um, TINY.coatings, preset="draft", cache_dir=tmp_path / "cache",
                                  max_time_s=2.0, progress=False)
    exp = tmp_path / "experiment"
    write_experiment(exp, TINY, seed=3, model=model)
    truth = pd.read_csv(exp / "truth" / "conditions.csv")
    speeds = {(c.chamber_height_um, c.bottom_coating): c.speed_um_per_s for c in model}
    assert [speeds[(r.chamber_height_um, r.bottom_coating)] for r in truth.itertuples()] == \
        truth.model_speed_um_per_s.tolist()
    assert main(["analyze", str(exp / "manifest.csv"), "--out", str(tmp_path / "analysis")]) == 0
    a = tmp_path / "analysis"
    for f in ("cells.csv", "conditions.csv", "days.csv", "stats.csv", "report.md", "run.json"):
        assert (a / f).exists(), f
    cond = pd.read_csv(a / "conditions.csv")
    assert len(cond) == 4 and cond.n_cells.min() > 0
    # the model's height effect shows even here: per coating, the faster chamber of the model is
    # the faster one in the analysis
    v = cond.set_index(["chamber_height_um", "bottom_coating"]).mean_vx_um_per_s
    for c in TINY.coatings:
        assert (v[(5.0, c)] > v[(10.0, c)]) == (speeds[(5.0, c)] > speeds[(10.0, c)]), c
    assert json.loads((a / "run.json").read_text())["command"] == "analyze"

    pred = predictions_table(runs, preset="draft")
    assert len(pred) == 4 and (pred.error == "").all() and (pred.speed_um_per_s > 0).all()
    (tmp_path / "model").mkdir()
    write_csv(tmp_path / "model" / "model_predictions.csv", pred)
    assert main(["compare", "--experiment", str(a), "--model", str(tmp_path / "model"),
                 "--out", str(tmp_path / "compare")]) == 0
    assert "wrote" in capsys.readouterr().out
    assert (tmp_path / "compare" / "compare.png").exists()
