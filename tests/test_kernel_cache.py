"""The compiled kernels are cached: a second process loads them instead of compiling them.

And where numba can write no cache at all, they still compile (uncached) and the import
does not fail. Nothing here is timed.
"""

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import handtrack
from handtrack import _numba

numba = pytest.importorskip("numba")

#: Computes forward kinematics once (the compiled chain) and prints what the cache did
#: and the frames' bytes.
PROBE = """
import json, numpy as np
from handtrack._fk_kernel import chain
from handtrack.kinematics import forward_kinematics
from handtrack.model import HandModel
q = np.random.default_rng(0).uniform(-0.5, 0.5, 26)
q[2] = 400.0
f = forward_kinematics(HandModel.default("right"), q)
print(json.dumps({"hits": sum(chain.stats.cache_hits.values()),
                  "misses": sum(chain.stats.cache_misses.values()),
                  "frames": (f.R.tobytes() + f.p.tobytes()).hex()}))
"""


def _probe(cache_dir: Path) -> dict:
    src = str(Path(handtrack.__file__).parents[1])
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir),
           "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                          env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_a_second_process_loads_the_kernel_from_the_cache(tmp_path):
    first = _probe(tmp_path)
    assert (first["hits"], first["misses"]) == (0, 1)  # compiled, and saved
    assert list(tmp_path.rglob("_fk_kernel.chain-*.nbi"))
    second = _probe(tmp_path)
    assert (second["hits"], second["misses"]) == (1, 0)  # loaded, not compiled
    assert second["frames"] == first["frames"]  # the cached code computes the same bits


def test_without_a_writable_cache_the_kernels_compile_uncached(monkeypatch, caplog):
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
    monkeypatch.setattr(impl, "_locator_classes", [])  # no place numba can write to
    monkeypatch.setattr(numba.config, "CACHE_LOCATOR_CLASSES", "", raising=False)
    monkeypatch.setattr(_numba, "_said_uncached", False)

    def twice(x):
        return 2.0 * x

    with caplog.at_level(logging.WARNING, logger="handtrack"):
        f = _numba.njit(cache=True)(twice)
        g = _numba.njit(cache=True, inline="always")(lambda x: x + 1.0)
    assert f(np.float64(1.5)) == 3.0 and g(1.0) == 2.0  # compiled all the same
    said = [r for r in caplog.records if "NUMBA_CACHE_DIR" in r.getMessage()]
    assert len(said) == 1  # once a process, not once a kernel
