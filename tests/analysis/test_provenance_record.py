"""What run.json records: the version of every library cellwet declares (core and extras, from its
package metadata; "not installed" for an absent extra), and the linking settings under the names of
the config keys that set them (search_range_um, memory_frames)."""

import json
from importlib.metadata import version

import numpy as np
import tifffile

from cellwet.analysis import provenance
from cellwet.analysis.config import KEYS
from cellwet.analysis.io import write_ome_tiff
from cellwet.analysis.pipeline import TrackSettings
from cellwet.cli import main


def test_libraries_are_the_declared_dependencies_with_their_versions():
    libs = provenance.library_versions()
    for name in ("numba", "statsmodels", "matplotlib", "numpy", "trackpy"):  # core: installed
        assert libs[name] == version(name)
    for name in ("distributed", "bioio", "laptrack", "cellpose"):  # the extras: recorded either way
        assert name in libs and isinstance(libs[name], str)
    assert "pytest" not in libs and "ruff" not in libs  # the test tools are not what the numbers depend on
    assert all(v for v in libs.values())


def test_an_absent_extra_is_recorded_as_not_installed(monkeypatch):
    monkeypatch.setattr(provenance, "_declared_requirements",
                        lambda: ["numpy>=1", 'surely-not-a-package-cellwet>=1; extra == "x"'])
    assert provenance.library_versions() == {"numpy": version("numpy"),
                                             "surely-not-a-package-cellwet": provenance.NOT_INSTALLED}


def test_run_json_records_the_linking_settings_under_the_config_names(tmp_path):
    assert set(provenance.CONFIG_NAMES.values()) == {"search_range_um", "memory_frames"}
    assert {KEYS["linking"][v]: v for v in provenance.CONFIG_NAMES.values()} == provenance.CONFIG_NAMES
    rec = provenance.settings_record(TrackSettings(max_step_um=9.0, gap_frames=3))
    assert (rec["search_range_um"], rec["memory_frames"]) == (9.0, 3)
    assert "max_step_um" not in rec and "gap_frames" not in rec
    lab = np.zeros((6, 40, 60), np.uint16)
    for t in range(6):
        lab[t, 10:20, 10 + t:20 + t] = 1
    write_ome_tiff(tmp_path / "m.ome.tif", (100 + 1000 * (lab > 0)).astype(np.uint16), axes="TYX",
                   pixel_size_um=1.0, frame_interval_s=10.0)
    tifffile.imwrite(tmp_path / "masks.tif", lab)
    assert main(["track", str(tmp_path / "m.ome.tif"), "--masks", str(tmp_path / "masks.tif"), "--modality",
                 "fluorescence", "--out", str(tmp_path / "o")]) == 0
    rj = json.loads((tmp_path / "o" / "run.json").read_text())
    assert (rj["settings"]["search_range_um"], rj["settings"]["memory_frames"]) == (8.0, 2)
    assert rj["libraries"]["numba"] == version("numba") and rj["libraries"]["statsmodels"] == version("statsmodels")
