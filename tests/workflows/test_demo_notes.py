import pandas as pd

from cellwet.workflows.demo import model_notes


def test_demo_report_names_each_unsteady_condition_and_the_coating_trend():
    pred = pd.DataFrame({"chamber_height_um": [5.0, 5.0, 10.0, 10.0],
                         "bottom_coating": ["PDMS", "PEG", "PDMS", "PEG"],
                         "speed_um_per_s": [0.23, 0.30, 0.11, 0.10],
                         "steady": [False, True, True, True]})
    text = model_notes(pred)
    assert "faster than its PDMS-bottom one at h = 5 um." in text  # not at 10, where PEG is slower
    assert "Not steady by the run's time limit: h = 5 um PDMS." in text
    assert "The model's PDMS-bottom speed falls with the chamber height: 13.80 / 6.60 um/min at h = 5 / 10 um." \
        in text
    assert "faster than" not in model_notes(pred.assign(steady=True, speed_um_per_s=[0.3, 0.2, 0.3, 0.2]))


def test_demo_report_states_the_contacts_it_reads_from_the_table():
    # the demo's six conditions under the unit reading (the 10 um PEG ratio set to 0 here, to test "none";
    # the committed table has 0.22): PDMS touches both faces, PEG lifts off the bottom
    pred = pd.DataFrame({"chamber_height_um": [5.0, 7.0, 10.0] * 2,
                         "bottom_coating": ["PDMS"] * 3 + ["PEG"] * 3,
                         "speed_um_per_s": [0.0599, 0.0347, 0.0228, 0.0776, 0.0492, 0.0296],
                         "steady": [True] * 6,
                         "contact_ratio_bottom_over_top": [1.0, 1.0, 0.99, 0.73, 0.47, 0.0]})
    text = model_notes(pred)
    assert "PEG-bottom speed falls with the chamber height" in text
    assert "bottom contact is 0.73 / 0.47 / none of its top one at h = 5 / 7 / 10 um" in text
    assert "touches both faces alike (bottom/top contact 1.00 / 1.00 / 0.99)" in text
    assert "let go of the top face" not in text


def test_demo_report_says_when_the_pdms_cell_let_go_of_the_top_face():
    pred = pd.DataFrame({"chamber_height_um": [5.0, 7.0], "bottom_coating": ["PDMS", "PDMS"],
                         "speed_um_per_s": [0.23, 0.35], "steady": [True, True],
                         "contact_ratio_bottom_over_top": [0.91, None]})  # no top contact at 7 um
    text = model_notes(pred)
    assert "At h = 7 um the PDMS-bottom cell let go of the top face" in text and "At h = 5" not in text
    assert "PDMS-bottom speed rises with the chamber height" in text
