"""``cellwet compare``'s inputs: a bad cells.csv or model table is one line naming the file and
the column (exit 2), never a traceback and never an agreement over no or duplicated conditions."""

import numpy as np
import pandas as pd
import pytest

CONDITIONS = [(5.0, "PDMS"), (5.0, "PEG"), (7.0, "PDMS"), (7.0, "PEG")]


def cells_table(seed=0):
    """3 days x 4 cells per condition, each with a V_x and an area ratio."""
    rng = np.random.default_rng(seed)
    rows = [dict(day=day, chamber_height_um=h, bottom_coating=c, vx_um_per_s=rng.normal(0.05, 0.005),
                 area_ratio_bottom_over_top=rng.normal(1.3, 0.1))
            for h, c in CONDITIONS for day in (1, 2, 3) for _ in range(4)]
    return pd.DataFrame(rows).rename_axis("cell_id").reset_index()


def model_table():
    return pd.DataFrame(dict(chamber_height_um=[h for h, _ in CONDITIONS],
                             bottom_coating=[c for _, c in CONDITIONS],
                             speed_um_per_s=[0.05, 0.06, 0.045, 0.055],
                             contact_ratio_bottom_over_top=[1.2, 1.1, 1.3, 1.4]))


def run_compare(tmp_path, capsys, cells=None, model=None):
    """``cellwet compare`` of the tables (object columns written as given): exit code, stderr lines."""
    from cellwet.cli import main

    exp = tmp_path / "exp"
    exp.mkdir(exist_ok=True)
    (cells_table() if cells is None else cells).to_csv(exp / "cells.csv", index=False)
    (model_table() if model is None else model).to_csv(tmp_path / "model.csv", index=False)
    rc = main(["compare", "--experiment", str(exp), "--model", str(tmp_path / "model.csv"),
               "--out", str(tmp_path / "o")])
    cap = capsys.readouterr()
    return rc, cap.err.strip().splitlines(), cap.out


def refused(tmp_path, capsys, *words, **tables):
    rc, err, _ = run_compare(tmp_path, capsys, **tables)
    assert rc == 2 and len(err) == 1, err
    for w in words:
        assert w in err[0], err
    assert not (tmp_path / "o").exists()
    return err[0]


def with_value(df, col, row, value):
    df = df.astype({col: object})
    df.loc[row, col] = value
    return df


def test_the_valid_tables_compare_over_their_four_conditions(tmp_path, capsys):
    rc, err, out = run_compare(tmp_path, capsys)
    assert rc == 0, err
    assert "agreement over 4 condition(s)" in out


@pytest.mark.parametrize("col, value, words", [
    ("contact_ratio_bottom_over_top", "abc", ["row 2: contact_ratio_bottom_over_top = abc is not a number"]),
    ("contact_ratio_bottom_over_top", "inf", ["row 2: contact_ratio_bottom_over_top = inf", "finite"]),
    ("contact_ratio_bottom_over_top", -1.0, ["row 2: contact_ratio_bottom_over_top = -1", ">= 0"]),
    ("effective_height_um", "abc", ["row 2: effective_height_um = abc is not a number"]),
])
def test_a_model_number_column_that_is_not_a_finite_number_is_refused(col, value, words, tmp_path, capsys):
    """A contact ratio 'abc' once crashed with a TypeError while plotting."""
    model = model_table().assign(effective_height_um=4.0)
    refused(tmp_path, capsys, "model", "model.csv", *words, model=with_value(model, col, 0, value))


def test_an_empty_contact_ratio_in_the_model_is_accepted(tmp_path, capsys):
    rc, err, out = run_compare(tmp_path, capsys,
                               model=with_value(model_table(), "contact_ratio_bottom_over_top", 1, np.nan))
    assert rc == 0 and "agreement over 4 condition(s)" in out, err


@pytest.mark.parametrize("rows", [slice(None), [3]])
def test_experiment_rows_without_a_day_are_refused(rows, tmp_path, capsys):
    """A day column all empty once crashed with an IndexError."""
    cells = cells_table()
    cells.loc[cells.index[rows], "day"] = np.nan
    n = len(cells.index[rows])
    refused(tmp_path, capsys, "experiment", "cells.csv", f"{n} row(s) with an empty day", cells=cells)


@pytest.mark.parametrize("value, words", [("abc", ["row 3: area_ratio_bottom_over_top = abc is not a number"]),
                                          ("inf", ["row 3: area_ratio_bottom_over_top = inf", "finite"])])
def test_an_experiment_area_ratio_that_is_not_a_finite_number_is_refused(value, words, tmp_path, capsys):
    """An area ratio 'abc' once crashed with a TypeError taking the median."""
    cells = with_value(cells_table(), "area_ratio_bottom_over_top", 1, value)
    refused(tmp_path, capsys, "experiment", "cells.csv", *words, cells=cells)


def test_a_model_at_other_heights_is_plotted_and_its_agreement_said_to_be_over_no_condition(tmp_path, capsys):
    # a model swept at other heights than the experiment's, same coatings: the plot is the use
    rc, err, out = run_compare(tmp_path, capsys, model=model_table().assign(chamber_height_um=[4.0, 4.0, 8.0, 8.0]))
    assert rc == 0, err
    assert "the plot shows both, the agreement is not computed" in out and "agreement over 0 condition(s)" in out


@pytest.mark.parametrize("col, values", [
    ("bottom_coating", ["GLASS", "PLL", "GLASS", "PLL"]),
])
def test_a_model_without_a_condition_in_common_with_the_experiment_is_refused(col, values, tmp_path, capsys):
    """These once exited 0 with an agreement 'over 0 condition(s)' of NaN."""
    msg = refused(tmp_path, capsys, "exp", "model.csv", "no condition in common",
                  model=model_table().assign(**{col: values}))
    assert "experiment's V_x are at 5 um PDMS, 5 um PEG, 7 um PDMS, 7 um PEG" in msg
    assert "GLASS" in msg


@pytest.mark.parametrize("speed", [0.0, -0.05])
def test_model_speeds_all_zero_or_backwards_have_no_condition_in_common(speed, tmp_path, capsys):
    # a signed speed is the model's (a cell may crawl backwards), but the agreement's ratios are over
    # positive ones: none is no comparison
    refused(tmp_path, capsys, "no condition in common", "positive speeds at none",
            model=model_table().assign(speed_um_per_s=speed))


@pytest.mark.parametrize("col, value, expected", [
    ("chamber_height_um", np.nan, "chamber_height_um = empty; expected a finite positive number"),
    ("chamber_height_um", np.inf, "chamber_height_um = inf; expected a finite positive number"),
    ("chamber_height_um", 0.0, "chamber_height_um = 0; expected a finite positive number"),
    ("speed_um_per_s", np.nan, "speed_um_per_s = empty; expected a finite speed"),
    ("speed_um_per_s", np.inf, "speed_um_per_s = inf; expected a finite speed"),
])
@pytest.mark.parametrize("rows", ["all", "one"])
def test_an_empty_infinite_or_negative_model_height_or_speed_is_refused(col, value, expected, rows,
                                                                         tmp_path, capsys):
    """All heights or speeds empty once exited 0 over 0 conditions; a speed of inf once gave an
    agreement of NaN."""
    model = model_table()
    if rows == "all":
        model[col] = value
    else:
        model.loc[2, col] = value
    refused(tmp_path, capsys, "model", "model.csv", f"row {2 if rows == 'all' else 4}: {expected}", model=model)


def test_a_failed_simulations_empty_speed_is_kept_out_of_the_agreement(tmp_path, capsys):
    """``cellwet predict`` writes an empty speed with the error of a run that failed: not refused,
    that condition is left out of the agreement."""
    model = model_table().assign(error="")
    model.loc[1, ["speed_um_per_s", "error"]] = [np.nan, "run failed: blew up"]
    rc, err, out = run_compare(tmp_path, capsys, model=model)
    assert rc == 0 and "agreement over 3 condition(s)" in out, err


def test_a_model_that_only_failed_has_no_condition_in_common(tmp_path, capsys):
    model = model_table().assign(speed_um_per_s=np.nan, error="run failed")
    refused(tmp_path, capsys, "no condition in common", "positive speeds at none", model=model)


def test_duplicate_model_conditions_are_refused(tmp_path, capsys):
    """Two rows of one condition with different speeds once gave an agreement 'over 8 conditions'."""
    model = pd.concat([model_table(), model_table().assign(speed_um_per_s=lambda d: 10 * d.speed_um_per_s)],
                      ignore_index=True)
    refused(tmp_path, capsys, "model.csv", "rows 2, 6", "chamber_height_um 5, bottom_coating PDMS given 2 times",
            "3 more condition(s) repeated", "one row per condition", model=model)


@pytest.mark.parametrize("value", [np.inf, -np.inf])
def test_an_infinite_experiment_vx_is_refused(value, tmp_path, capsys):
    """A V_x of inf once gave an agreement of inf with exit 0."""
    cells = with_value(cells_table(), "vx_um_per_s", 4, value)
    refused(tmp_path, capsys, "experiment", "cells.csv", "row 6: vx_um_per_s =", "inf", "expected a finite speed",
            cells=cells)


def test_an_empty_experiment_vx_is_accepted(tmp_path, capsys):
    """Confocal cells have an area ratio and no V_x (cellwet analyze writes them empty)."""
    rc, err, out = run_compare(tmp_path, capsys, cells=with_value(cells_table(), "vx_um_per_s", 4, np.nan))
    assert rc == 0 and "agreement over 4 condition(s)" in out, err


def test_experiment_rows_without_a_coating_are_refused(tmp_path, capsys):
    """They were dropped silently; cellwet analyze writes a coating on every row (the manifest
    refuses an empty one)."""
    cells = cells_table()
    cells.loc[[5, 6, 7], "bottom_coating"] = np.nan
    refused(tmp_path, capsys, "experiment", "cells.csv", "3 row(s) with an empty bottom_coating", "first: row 7",
            cells=cells)


def test_model_rows_without_a_coating_are_refused(tmp_path, capsys):
    refused(tmp_path, capsys, "model", "model.csv", "1 row(s) with an empty bottom_coating", "first: row 3",
            model=with_value(model_table(), "bottom_coating", 1, np.nan))


@pytest.mark.parametrize("value, shown", [(np.nan, "empty"), (0.0, "0"), (-5.0, "-5")])
def test_an_experiment_height_that_is_not_finite_and_positive_is_refused(value, shown, tmp_path, capsys):
    """A row without a height was dropped silently from the comparison."""
    cells = with_value(cells_table(), "chamber_height_um", 0, value)
    refused(tmp_path, capsys, "experiment", "cells.csv", f"row 2: chamber_height_um = {shown}; expected a finite",
            cells=cells)


def test_any_table_a_user_gives_with_a_column_named_twice_is_refused(tmp_path):
    # read_table serves every command's CSV inputs: pandas would read the second as NAME.1 silently
    from cellwet import CellwetError
    from cellwet.outputs import read_table

    f = tmp_path / "model.csv"
    f.write_text("chamber_height_um,bottom_coating,speed_um_per_s,speed_um_per_s,\n5,PDMS,0.1,0.2,\n")
    with pytest.raises(CellwetError, match=r"model .*model.csv: column 'speed_um_per_s' appears twice in the "
                                           r"header \(columns 3 and 4\)"):
        read_table(f, what="model")
    f.write_text("chamber_height_um,bottom_coating,speed_um_per_s,,\n5,PDMS,0.1,,\n")  # empty names: no clash
    assert list(read_table(f, what="model").columns[:3]) == ["chamber_height_um", "bottom_coating", "speed_um_per_s"]
