"""The experiment report (``cellwet analyze``'s report.md): well-formed markdown tables whose cells
sit under their headings, speeds in one unit (um/min) in every table, a SuperPlot legend of days,
and sentences about the comparisons only where stats.csv has the numbers they state."""

import re

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from cellwet import stats as cstats
from cellwet.report.experiment import comparison_sections, md_cell, speeds_per_min, superplot_figure
from cellwet.synth.experiment import SynthConfig, write_experiment
from cellwet.workflows.analyze import analyze_manifest

# 2 heights x 2 coatings, 2 days, 16 frames 7.5 s apart (the model's cells cross a 120 um chamber
# fast): 8 DIC files of a few cells, one confocal pair per day
TINY = SynthConfig(heights_um=(5.0, 10.0), coatings=("PDMS", "PEG"), lengths_um=(120.0,), days=2,
                   cells_per_chamber=6, n_frames=16, frame_interval_s=7.5, confocal_cells=2, confocal_time_points=1)


def split_row(line: str) -> list[str]:
    """The cells of a markdown table row: split at ``|`` not preceded by a backslash (GFM)."""
    inner = line.strip()
    assert inner.startswith("|") and inner.endswith("|"), line
    return [c.strip() for c in re.split(r"(?<!\\)\|", inner[1:-1])]


def md_tables(text: str) -> list[list[list[str]]]:
    """Every table of a markdown text: runs of lines starting with ``|``, as rows of cells."""
    tables, cur = [], []
    for line in text.splitlines() + [""]:
        if line.lstrip().startswith("|"):
            cur.append(split_row(line))
        elif cur:
            tables.append(cur)
            cur = []
    return tables


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    exp = tmp_path_factory.mktemp("tiny") / "experiment"
    write_experiment(exp, TINY, seed=3)
    out = tmp_path_factory.mktemp("tiny_analysis") / "analysis"
    analyze_manifest(exp / "manifest.csv", out=out)
    return out


def test_every_report_table_row_has_its_headers_cells(report_dir):
    tables = md_tables((report_dir / "report.md").read_text())
    assert len(tables) == 3  # conditions, speed comparisons, area-ratio comparisons
    for rows in tables:
        header, rule, body = rows[0], rows[1], rows[2:]
        assert all(set(c) == {"-"} for c in rule) and len(rule) == len(header)
        assert body
        for r in body:
            assert len(r) == len(header), (header, r)


def test_comparisons_table_holds_the_stats_numbers_under_their_headings(report_dir):
    stats = pd.read_csv(report_dir / "stats.csv")
    stats = stats[stats.quantity == "vx_um_per_s"]
    comp = md_tables((report_dir / "report.md").read_text())[1]
    header, body = comp[0], comp[2:]
    assert len(body) == len(stats) == 6  # 4 conditions, all pairs
    assert stats.p_t_welch_cells.notna().sum() >= 2  # numbers, not only NaN, are compared
    col = {h: i for i, h in enumerate(header)}
    assert "mean_vx_a_um_per_min" in col and not any(h.endswith("_um_per_s") for h in header)
    for r, (_, s) in zip(body, stats.iterrows()):
        assert r[col["condition_a"]].replace("\\|", "|") == s.condition_a
        assert "\\|" in r[col["condition_a"]]  # the label's | kept, escaped
        assert float(r[col["mean_vx_a_um_per_min"]]) == pytest.approx(60 * s.mean_vx_a_um_per_s, rel=1e-3, nan_ok=True)
        assert float(r[col["p_t_welch_cells"]]) == pytest.approx(s.p_t_welch_cells, rel=1e-3, nan_ok=True)
        assert float(r[col["hedges_g_cells"]]) == pytest.approx(s.hedges_g_cells, rel=1e-3, nan_ok=True)


def test_conditions_table_speeds_are_per_minute(report_dir):
    cond = pd.read_csv(report_dir / "conditions.csv")
    rows = md_tables((report_dir / "report.md").read_text())[0]
    header, body = rows[0], rows[2:]
    assert not any(h.endswith("_um_per_s") for h in header)
    i = header.index("mean_vx_um_per_min")
    np.testing.assert_allclose([float(r[i]) for r in body], 60 * cond.mean_vx_um_per_s, rtol=1e-3)


def test_md_cell_and_speed_units():
    assert md_cell("a=1 | b=PEG") == "a=1 \\| b=PEG"
    assert md_cell(0.123456) == "0.1235"
    df = pd.DataFrame({"mean_vx_um_per_s": [0.1], "n_cells": [3]})
    shown = speeds_per_min(df)
    assert list(shown.columns) == ["mean_vx_um_per_min", "n_cells"]
    assert shown.mean_vx_um_per_min.iloc[0] == pytest.approx(6.0)
    assert df.mean_vx_um_per_s.iloc[0] == 0.1  # the caller's frame is untouched


def test_superplot_has_a_legend_of_days():
    cells = pd.DataFrame({"vx_um_per_s": [0.1, 0.12, 0.2, 0.22, 0.15, 0.16],
                          "day": [1, 2, 1, 2, 1, 3], "bottom_coating": ["PDMS"] * 4 + ["PEG"] * 2,
                          "chamber_height_um": [5.0] * 6})
    fig = superplot_figure(cells)
    try:
        leg = fig.axes[0].get_legend()
        assert leg is not None
        assert [t.get_text() for t in leg.get_texts()] == ["day 1", "day 2", "day 3"]
    finally:
        plt.close(fig)


def test_ratio_table_holds_the_ratio_rows_of_stats_csv(report_dir):
    s = pd.read_csv(report_dir / "stats.csv")
    s = s[s.quantity == "area_ratio_bottom_over_top"]
    rows = md_tables((report_dir / "report.md").read_text())[2]
    header, body = rows[0], rows[2:]
    assert len(s) >= 3 and len(body) == len(s) and s.p_ranksum_ratio_cells.notna().all()
    col = {h: i for i, h in enumerate(header)}
    for r, (_, x) in zip(body, s.iterrows()):
        for c in ("median_ratio_a", "median_ratio_b", "p_ranksum_ratio_cells", "p_ranksum_ratio_day_medians",
                  "p_ranksum_ratio_day_medians_holm"):
            assert float(r[col[c]]) == pytest.approx(x[c], rel=1e-3, abs=1e-12), c
        assert int(r[col["n_cells_a"]]) == x.n_cells_a and int(r[col["n_days_b"]]) == x.n_days_b
    text = (report_dir / "report.md").read_text()
    assert "exact Wilcoxon rank-sum (Mann-Whitney U) test on the day medians" in text
    assert "(see stats.csv)" not in text


def _comparisons():
    """stats.csv of two speed conditions and three ratio conditions on 3 days each."""
    rng = np.random.default_rng(7)
    rows = []
    for h, coat, v, ratio in ((5.0, "PDMS", 0.20, 0.9), (10.0, "PDMS", 0.12, 2.2), (5.0, "PEG", np.nan, 0.45)):
        for day in (1, 2, 3):
            if np.isfinite(v):
                rows += [dict(source="dic", day=day, chamber_height_um=h, bottom_coating=coat, chamber_length_um=360.0,
                              vx_um_per_s=x, area_ratio_bottom_over_top=np.nan) for x in rng.normal(v, 0.02, 8)]
            rows += [dict(source="confocal", day=day, chamber_height_um=h, bottom_coating=coat,
                          chamber_length_um=np.nan, vx_um_per_s=np.nan, area_ratio_bottom_over_top=x)
                     for x in rng.normal(ratio, 0.05, 4)]
    return cstats.compare_conditions(pd.DataFrame(rows))


def test_sentences_state_the_day_level_headline_and_the_caveats():
    c = _comparisons()
    before = c.copy()
    text = "\n".join(comparison_sections(c))
    pd.testing.assert_frame_equal(c, before)
    sp = c[c.quantity == "vx_um_per_s"].iloc[0]
    assert "Day level (the headline; a day is one replicate): Welch t-test on the day means" in text
    assert f"p = {sp.p_t_day_means:.2g}, Holm {sp.p_t_day_means_holm:.2g}" in text
    assert "Cell level (the paper's tests" in text and "overstate the evidence when days differ" in text
    assert "Mixed model (`p_mixed_model_day`" in text and "anticonservative" in text and "not a headline" in text
    assert "exact Wilcoxon rank-sum (Mann-Whitney U) test on the day medians" in text
    assert "With 3 vs 3 days the smallest p this test can give is 0.1" in text
    assert "Cell level (the paper's test: Wilcoxon rank-sum on cells" in text
    assert "3 comparison(s); each row of the table gives both medians" in text


def test_no_sentence_claims_a_number_that_is_absent():
    c = _comparisons()
    speed_only = "\n".join(comparison_sections(c[c.quantity == "vx_um_per_s"]))
    assert "No contact-area ratios to compare" in speed_only and "Mann-Whitney" not in speed_only
    ratio_only = "\n".join(comparison_sections(c[c.quantity == "area_ratio_bottom_over_top"]))
    assert "No two conditions with tracked cells to compare for V_x." in ratio_only
    assert "Welch t-test on the day means" not in ratio_only and "Mixed model" not in ratio_only
    # no day-level p-values (one day per condition), no mixed-model p-value: no sentence quoting them
    blank = c.assign(p_t_day_means=np.nan, p_t_day_means_holm=np.nan, p_mixed_model_day=np.nan,
                     p_ranksum_ratio_day_medians=np.nan, p_ranksum_ratio_day_medians_holm=np.nan,
                     mixed_model_warnings="")
    text = "\n".join(comparison_sections(blank))
    assert "the headline" not in text and "Mann-Whitney" not in text and "Mixed model (" not in text
    assert text.count("no day-level p-value is computed") == 2 and "Mixed model: no p-value" in text
    assert "Cell level (the paper's tests" in text  # those numbers are there
    empty = "\n".join(comparison_sections(cstats.compare_conditions(pd.DataFrame(columns=cstats.CONDITION_KEYS))))
    assert "p =" not in empty and "p <" not in empty


def _speed_rows(p_day, p_holm, p_mixed):
    """stats.csv rows of speed comparisons with the given day-level and mixed-model p-values (one
    row per value), the other columns as compare_conditions writes them."""
    base = _comparisons()
    row = base[base.quantity == "vx_um_per_s"].iloc[[0]]
    rows = [row.assign(p_t_day_means=a, p_t_day_means_holm=b, p_mixed_model_day=m,
                       condition_b=f"{row.condition_b.iloc[0]} #{i}")
            for i, (a, b, m) in enumerate(zip(p_day, p_holm, p_mixed))]
    return pd.concat(rows, ignore_index=True)


def test_a_p_value_below_alpha_never_prints_as_alpha():
    # p = 0.0496 after Holm is below 0.05: not "0.05" in the sentence that says so
    text = "\n".join(comparison_sections(_speed_rows([0.0496], [0.0496], [0.2])))
    assert "1 of 1 below 0.05 after Holm" in text and "p = 0.0496, Holm 0.0496" in text
    assert "p = 0.05," not in text and "Holm 0.05)" not in text
    # 0.0503 is not below: "None is below 0.05 ... smallest: ... p = 0.0503", never "0.05"
    text = "\n".join(comparison_sections(_speed_rows([0.0503], [0.0503], [0.2])))
    assert "None is below 0.05 after Holm" in text and "p = 0.0503, Holm 0.0503" in text
    # the area-ratio day level's "smallest p" too
    c = _comparisons()
    rr = c[c.quantity == "area_ratio_bottom_over_top"].assign(p_ranksum_ratio_day_medians=0.0503,
                                                              p_ranksum_ratio_day_medians_holm=0.0496)
    text = "\n".join(comparison_sections(rr))
    assert "3 of 3 below 0.05 after Holm" in text and "p = 0.0503, Holm 0.0496" in text
    far = "\n".join(comparison_sections(_speed_rows([0.0123], [0.0123], [0.2])))
    assert "p = 0.012, Holm 0.012" in far  # two figures away from alpha


def test_the_mixed_model_sentence_names_a_most_only_where_it_is_below():
    # the mixed model's p is below the day-means test's in 0 of 2: no "most" pair is named
    text = "\n".join(comparison_sections(_speed_rows([0.01, 0.2], [0.02, 0.2], [0.03, 0.5])))
    assert "it is below the day-means t-test's p in 0 of 2." in text and "most:" not in text
    # in 1 of 2: the one where it is below, not the other
    sp = _speed_rows([0.01, 0.2], [0.02, 0.2], [0.03, 0.1])
    text = "\n".join(comparison_sections(sp))
    assert "it is below the day-means t-test's p in 1 of 2 (most: " in text
    assert "#1 um, 0.1 against 0.2)" in text and "0.03 against" not in text
