import numpy as np
import pytest

from pixmig_cl import runtime as _runtime


@pytest.fixture(scope="session")
def rt():
    """One OpenCL context for the whole test run."""
    return _runtime.get_runtime()


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)
