"""The Examples sections of the public API's docstrings run as written (doctest)."""

import doctest
import importlib
import inspect

import pytest

MODULES = ["upsample", "filtering", "geodesic_filter", "enrichment", "painterly", "warping",
           "imagefile", "compare"]


class _UnwrappingFinder(doctest.DocTestFinder):
    """Line numbers from the function itself, not from `checks.keyword_checked`'s
    wrapper (whose code lives in checks.py): a failure names the right line."""

    def _find_lineno(self, obj, source_lines):
        if inspect.isfunction(obj):
            obj = inspect.unwrap(obj)
        return super()._find_lineno(obj, source_lines)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(f"pixmig_cl.{name}")
    finder = _UnwrappingFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS, verbose=False)
    for test in finder.find(module, module.__name__):
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0


def test_examples_of_wrapped_functions_name_their_own_lines():
    from pixmig_cl import geodesic_filter

    tests = {t.name: t for t in _UnwrappingFinder().find(geodesic_filter)}
    test = tests["pixmig_cl.geodesic_filter.geodesic"]
    source, start = inspect.getsourcelines(inspect.unwrap(geodesic_filter.geodesic))
    assert start <= test.lineno < start + len(source)
