"""The Examples sections of the public API's docstrings run as written (doctest)."""

import doctest
import importlib

import pytest

MODULES = ["upsample", "filtering", "geodesic_filter", "enrichment", "painterly", "warping",
           "imagefile", "compare"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(f"pixmig_cl.{name}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS, verbose=False)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0
