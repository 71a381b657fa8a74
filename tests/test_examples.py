"""The examples of the documentation are right: every ``>>>`` example of the package runs as
doctest runs it and prints what it says, and the calls mission software makes first (those
``import fieldplan`` exposes) each show one."""

import doctest
import importlib
import inspect
import pkgutil
import warnings

import pytest

import fieldplan

ROOMS = ("fieldplan.controller", "fieldplan.fields", "fieldplan.planner")


def _modules():
    names = ["fieldplan"] + [f"fieldplan.{m.name}" for m in pkgutil.iter_modules(fieldplan.__path__)]
    for room in ROOMS:
        pkg = importlib.import_module(room)
        names += [room] + [f"{room}.{m.name}" for m in pkgutil.iter_modules(pkg.__path__)]
    return sorted(set(names))


MODULES = _modules()


@pytest.mark.parametrize("name", MODULES)
def test_the_examples_of_a_module_print_what_they_say(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")                    # a field's notes are warnings
        for test in finder.find(module, name, module=module):
            runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} failed"


def test_the_first_calls_each_have_an_example():
    missing = [n for n in fieldplan._API if ">>>" not in (inspect.getdoc(getattr(fieldplan, n)) or "")]
    assert not missing
    assert len(MODULES) > 60 and "fieldplan.cli" in MODULES and "fieldplan.controller.law_kernels" in MODULES


def test_import_fieldplan_gives_the_main_calls_and_nothing_else_is_installed():
    """The main calls from the one package; its rooms under its name only."""
    for name in fieldplan._API:
        assert getattr(fieldplan, name) is getattr(importlib.import_module(f"fieldplan.{fieldplan._API[name]}"), name)
    assert fieldplan.planner is importlib.import_module("fieldplan.planner")
    with pytest.raises(AttributeError):
        fieldplan.no_such_call
    from importlib import metadata
    top = metadata.distribution("fieldplan").read_text("top_level.txt")
    assert top is None or top.split() == ["fieldplan"]
