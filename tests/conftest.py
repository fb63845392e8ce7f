import os

os.environ.setdefault("MPLBACKEND", "Agg")  # before matplotlib is imported; the library never sets one

import numpy as np
import pytest

from cellwet.synth.experiment import SynthConfig, write_experiment
from cellwet.workflows.analyze import analyze_manifest
from cellwet.workflows.demo import BUNDLED_SEED


@pytest.fixture(autouse=True)
def _raise_on_fp_errors():
    old = np.seterr(all="raise", under="ignore")
    yield
    np.seterr(**old)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def bundled(tmp_path_factory):
    """The bundled synthetic experiment (synthetic_data/), regenerated from its seed."""
    out = tmp_path_factory.mktemp("synth") / "experiment"
    write_experiment(out, SynthConfig.small(), seed=BUNDLED_SEED)
    return out


@pytest.fixture(scope="session")
def analysed(bundled, tmp_path_factory):
    """``cellwet analyze`` of the bundled experiment, its stacks and confocal pairs on 2 processes
    (each file's work does not depend on where it runs: the tables equal a 1-process run's, checked
    on the bundle with ``cmp``)."""
    out = tmp_path_factory.mktemp("analysis")
    analyze_manifest(bundled / "manifest.csv", out=out, force=True, jobs=2)
    return out
