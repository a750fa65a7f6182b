import numpy as np
import pytest

import bifac3_model as bm


@pytest.fixture
def prototype():
    return bm.PROTOTYPE


@pytest.fixture
def rng():
    return np.random.default_rng(20141215)
