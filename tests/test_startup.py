"""Start-up: ``import handtrack`` and the command's parsers load none of the heavy libraries.

Each check runs in a fresh interpreter and reads ``sys.modules``; it times nothing.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import handtrack

#: Loaded only by what uses them (the tracker, the detector, the viewer, batch, plots, export).
HEAVY = ("numba", "pinocchio", "ai_edge_litert", "rerun", "distributed", "dask", "matplotlib",
         "pandas", "bvhio")

#: ``handtrack COMMAND --help`` in a fresh interpreter; prints the heavy modules it loaded.
PROBE = """
import contextlib, io, json, sys
import handtrack, handtrack.cli
dir(handtrack)
parser = handtrack.cli.build_parser()
argv = sys.argv[1:] + ["--help"]
with contextlib.redirect_stdout(io.StringIO()) as out, contextlib.suppress(SystemExit):
    parser.parse_args(argv)
assert "usage: handtrack" in out.getvalue()
print(json.dumps(sorted({m.split(".")[0] for m in sys.modules} & set(HEAVY))))
"""

def _heavy_after(argv: list[str]) -> list[str]:
    src = str(Path(handtrack.__file__).parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    code = f"HEAVY = {HEAVY!r}\n{PROBE}"
    proc = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


# synth and bench are left out: their options' choices and defaults are the synthetic
# lights and scenarios and the pipeline's, whose modules load the renderer (numba).
@pytest.mark.parametrize("argv", [
    [], ["detect"], ["eval"], ["overlay"], ["export"], ["report"], ["track"], ["demo"],
    ["batch"],
], ids=lambda argv: " ".join(["handtrack", *argv, "--help"]))
def test_the_parsers_load_no_heavy_library(argv):
    assert _heavy_after(argv) == []


def test_the_public_names_load_on_first_use():
    assert set(handtrack.__all__) == {*handtrack._WHERE, "__version__"}
    for name in handtrack.__all__:
        assert name in dir(handtrack) and getattr(handtrack, name) is not None
    assert handtrack.io.read_poses is not None  # a submodule, as before the names were lazy
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        handtrack.nothing  # noqa: B018
