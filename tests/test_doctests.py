"""The docstring examples run, on data the package makes itself (``handtrack.synth``)."""

import doctest
import importlib
from pathlib import Path

import pytest

import handtrack

#: The modules whose docstrings hold examples.
MODULES = ("handtrack", "handtrack.api", "handtrack.detect", "handtrack.io._atomic",
           "handtrack.run", "handtrack.tracking.hand", "handtrack.tracking.tracker")
#: Modules whose examples are all skipped (``# doctest: +SKIP``): to be made to run.
SKIPPED = ()


@pytest.mark.parametrize("name", MODULES)
def test_the_examples_run(name):
    result = doctest.testmod(importlib.import_module(name), report=False,
                             optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0
    assert result.failed == 0


def test_every_module_with_examples_is_run():
    root = Path(handtrack.__file__).parent
    with_examples = {
        ".".join(("handtrack", *path.relative_to(root).with_suffix("").parts))
        .removesuffix(".__init__")
        for path in root.rglob("*.py") if ">>> " in path.read_text(encoding="utf-8")
    }
    assert with_examples == {*MODULES, *SKIPPED}
