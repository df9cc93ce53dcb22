"""Start-up of a 2-worker local cluster of Dask distributed and of Ray, whichever is importable.

    python benchmarks/bench_engine_startup.py [--repeat 3]

What docs/batch.md weighs in choosing the engine: the import, the local cluster's start,
the first task's round trip, 100 trivial tasks, and the shutdown, seconds. Ray is not a
dependency of handtrack: run this from an environment that has it (``pip install ray``)
to measure it.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys

DASK = """
import time
t0 = time.perf_counter()
from distributed import Client, LocalCluster
t1 = time.perf_counter()
def main():
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    client = Client(cluster)
    t2 = time.perf_counter()
    assert client.submit(lambda x: x + 1, 1).result() == 2
    t3 = time.perf_counter()
    client.gather([client.submit(lambda x: x * 2, i, pure=False) for i in range(100)])
    t4 = time.perf_counter()
    client.close()
    cluster.close()
    print(t1 - t0, t2 - t1, t3 - t2, t4 - t3, time.perf_counter() - t4)
if __name__ == "__main__":
    main()
"""

RAY = """
import time
t0 = time.perf_counter()
import ray
t1 = time.perf_counter()
ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
t2 = time.perf_counter()
@ray.remote(max_retries=2)
def f(x):
    return x + 1
assert ray.get(f.remote(1)) == 2
t3 = time.perf_counter()
ray.get([f.remote(i) for i in range(100)])
t4 = time.perf_counter()
ray.shutdown()
print(t1 - t0, t2 - t1, t3 - t2, t4 - t3, time.perf_counter() - t4)
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print("| engine | import s | local cluster start s | first task s | 100 tasks s | "
          "shutdown s |")
    print("|---|---|---|---|---|---|")
    for name, module, script in (("Dask distributed", "distributed", DASK), ("Ray", "ray", RAY)):
        if importlib.util.find_spec(module) is None:
            print(f"| {name} | not installed here | | | | |")
            continue
        for _ in range(args.repeat):
            proc = subprocess.run([sys.executable, "-W", "ignore", "-c", script],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                print(f"| {name} | failed: {proc.stderr.strip().splitlines()[-1]} | | | | |")
                break
            t = [float(x) for x in proc.stdout.split()[-5:]]
            print(f"| {name} | " + " | ".join(f"{x:.2f}" for x in t) + " |", flush=True)


if __name__ == "__main__":
    main()
