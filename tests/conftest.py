import os

os.environ.setdefault("MPLBACKEND", "Agg")  # before matplotlib is imported; the library never sets one

import numpy as np
import pytest


@pytest.fixture(autouse=True)
def _raise_on_fp_errors():
    old = np.seterr(all="raise", under="ignore")
    yield
    np.seterr(**old)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
