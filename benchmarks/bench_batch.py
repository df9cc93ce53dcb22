"""``handtrack batch`` on the 12 TI1K clips x COPIES: throughput, engine overhead, memory, faults.

    python benchmarks/bench_batch.py [--copies 4] [--kill-copies 1] [--work /tmp/bench_batch]

Each run is the command a user types (``handtrack batch INPUTS --out DIR``, the default
mode: the built-in detector, no init file), timed from outside, cluster start included:

* in this process, one clip after another (``--workers 0``): the sequential reference;
* a Dask LocalCluster of 1 worker, and of 2 (one thread each);
* with 2 workers, a worker SIGKILLed in mid-video; and the batch SIGKILLed after a few
  clips, then started again: their poses.json against the clean 2-worker run's.

The clips are symlinks in ``--work`` (never copied). Prints Markdown tables.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TI1K = ROOT / ".." / "shared" / "data" / "ti1k"
KINDS = ("rotation", "scale", "translation")
#: The 1-minute load average before and after each run: the machine is shared.
LOAD: list[float] = []


def console() -> str:
    return str(Path(sys.executable).with_name("handtrack"))


def make_inputs(work: Path, copies: int) -> list[str]:
    """Symlinks ``work/clips{copies}/copyK/KIND/N.mp4`` to the TI1K clips; their paths."""
    paths = []
    for k in range(1, copies + 1):
        for kind in KINDS:
            folder = work / f"clips{copies}" / f"copy{k}" / kind
            folder.mkdir(parents=True, exist_ok=True)
            for n in range(1, 5):
                link = folder / f"{n}.mp4"
                if not link.is_symlink():
                    link.symlink_to((TI1K / kind / f"{n}.mp4").resolve())
                paths.append(str(link))
    return paths


def batch(inputs: list[str], out: Path, *extra: str) -> float:
    """Run ``handtrack batch``; its wall time, seconds."""
    LOAD.append(os.getloadavg()[0])
    t0 = time.perf_counter()
    proc = subprocess.run([console(), "batch", *inputs, "--out", str(out), "--quiet", *extra],
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    LOAD.append(os.getloadavg()[0])
    if proc.returncode != 0:
        sys.exit(f"handtrack batch failed ({proc.returncode}): {proc.stderr.strip()}")
    return wall


def rows(out: Path) -> list[dict]:
    return json.loads((out / "index.json").read_text())["inputs"]


def same(out: Path, ref: Path) -> tuple[int, int]:
    """How many inputs' poses.json are byte-identical to the reference run's, of how many."""
    names = [r["name"] for r in rows(ref)]
    equal = sum((out / n / "poses.json").read_bytes() == (ref / n / "poses.json").read_bytes()
                for n in names)
    return equal, len(names)


def running(out: Path):
    for path in sorted((out / ".partial").glob("*/.running.json")):
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            continue
    return None


def wait_for(condition):
    while not (value := condition()):
        time.sleep(0.05)
    return value


def kill_worker_run(inputs: list[str], out: Path) -> tuple[float, int]:
    """2 workers, one SIGKILLed at the first task; wall time and the attempts over 1."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([console(), "batch", *inputs, "--out", str(out), "--quiet",
                             "--workers", "2"], start_new_session=True)
    info = wait_for(lambda: running(out))
    os.kill(info["pid"], signal.SIGKILL)
    if proc.wait() != 0:
        sys.exit("the batch with a killed worker failed")
    retried = sum((r["attempt"] or 1) - 1 for r in rows(out))
    return time.perf_counter() - t0, retried


def kill_run(inputs: list[str], out: Path, after: int) -> tuple[int, float]:
    """SIGKILL the batch once ``after`` clips are done, start it again; clips done before."""
    proc = subprocess.Popen([console(), "batch", *inputs, "--out", str(out), "--quiet",
                             "--workers", "2"], start_new_session=True)
    wait_for(lambda: len(list(out.glob("*/.done.json"))) >= after)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list(out.glob("*/.done.json")))
    wall = batch(inputs, out, "--workers", "2")
    return done, wall


def summary(name: str, out: Path, wall: float) -> dict:
    r = rows(out)
    task = [x["wall_s"] for x in r]
    return {"run": name, "videos": len(r), "frames": sum(x["frames"] for x in r),
            "lost": sum(x["lost"] for x in r), "wall_s": wall,
            "videos_per_hour": 3600.0 * len(r) / wall, "task_s_mean": statistics.mean(task),
            "cpu_s_mean": statistics.mean(x["cpu_s"] for x in r),
            "load": f"{LOAD[-2]:.1f} / {LOAD[-1]:.1f}",
            "rss_end_mb_max": max(x["rss_mb"] for x in r),
            "rss_peak_mb_max": max(x["rss_peak_mb"] for x in r),
            "rss_growth": growth(r)}


def growth(r: list[dict]) -> str:
    """Each worker's RSS at the end of its first and of its last task, MB, and tasks run."""
    by: dict[str, list[dict]] = {}
    for x in sorted(r, key=lambda x: x["finished"]):
        by.setdefault(x["worker"], []).append(x)
    return "; ".join(f"{xs[0]['rss_mb']:.0f} -> {xs[-1]['rss_mb']:.0f} over {len(xs)}"
                     for xs in by.values())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, default=4)
    parser.add_argument("--kill-copies", type=int, default=1)
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench_batch"))
    args = parser.parse_args()
    if not TI1K.is_dir():
        sys.exit(f"{TI1K} is absent: the benchmark needs the TI1K clips")
    work = args.work
    inputs = make_inputs(work, args.copies)
    results = []
    for name, extra in (("in this process (--workers 0)", ["--workers", "0"]),
                        ("Dask, 1 worker", ["--workers", "1"]),
                        ("Dask, 2 workers", ["--workers", "2"])):
        out = work / f"out_{len(inputs)}_{extra[-1]}"
        wall = batch(inputs, out, *extra, "--force")
        results.append(summary(name, out, wall))
        print(json.dumps(results[-1]), flush=True)
    ref = {w: work / f"out_{len(inputs)}_{w}" for w in ("0", "1", "2")}
    seq, one, two = results
    print(f"\n## handtrack batch, {len(inputs)} TI1K clips ({args.copies} copies of 12), "
          f"{os.cpu_count()} cores\n")
    print("| run | videos | frames (lost) | wall s | videos/hour | task wall s, mean | "
          "task CPU s, mean | load before / after | RSS at task end, max MB | peak MB | "
          "each worker's RSS, first -> last task, MB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        print(f"| {r['run']} | {r['videos']} | {r['frames']} ({r['lost']}) | {r['wall_s']:.1f} | "
              f"{r['videos_per_hour']:.0f} | {r['task_s_mean']:.2f} | {r['cpu_s_mean']:.2f} | "
              f"{r['load']} | {r['rss_end_mb_max']:.0f} | {r['rss_peak_mb_max']:.0f} | "
              f"{r['rss_growth']} |")
    print(f"\nscaling 2 workers / 1 worker: {two['videos_per_hour'] / one['videos_per_hour']:.2f}x")
    cpu = seq["cpu_s_mean"]
    print(f"one video's CPU time in this process: {cpu:.2f} s; on N free cores that is "
          f"{3600 / cpu:.0f} x N videos/hour")
    per_task = (one["wall_s"] - seq["wall_s"]) / seq["videos"]
    print(f"engine overhead, 1 worker against in-process: {per_task:+.2f} s a video "
          f"({one['wall_s'] - seq['wall_s']:+.1f} s over {seq['videos']}, cluster start "
          "included; the tasks' own times vary with the load)")
    outside = {r["run"]: r["wall_s"] - r["videos"] * r["task_s_mean"] for r in (seq, one)}
    extra = outside[one["run"]] - outside[seq["run"]]
    print(f"time outside the tasks: in-process {outside[seq['run']]:.1f} s, 1 worker "
          f"{outside[one['run']]:.1f} s: the engine adds {extra:.1f} s, "
          f"{extra / seq['videos']:.2f} s a video (cluster start, scheduling, the worker's "
          "imports)")
    for w in ("1", "2"):
        eq, n = same(ref[w], ref["0"])
        print(f"poses.json of the {w}-worker run identical to the in-process run's: {eq} of {n}")
    kill_inputs = make_inputs(work, args.kill_copies)
    clean = work / f"out_{len(kill_inputs)}_clean2"
    if len(kill_inputs) == len(inputs):
        clean = ref["2"]
    else:
        batch(kill_inputs, clean, "--workers", "2", "--force")
    out = work / f"out_{len(kill_inputs)}_killworker"
    subprocess.run(["rm", "-rf", str(out)], check=True)
    wall, retried = kill_worker_run(kill_inputs, out)
    eq, n = same(out, clean)
    print(f"\nworker SIGKILLed in mid-video ({len(kill_inputs)} clips, 2 workers): "
          f"{retried} task(s) run again, wall {wall:.1f} s; poses.json identical to the "
          f"clean run's: {eq} of {n}")
    out = work / f"out_{len(kill_inputs)}_killrun"
    subprocess.run(["rm", "-rf", str(out)], check=True)
    done, wall = kill_run(kill_inputs, out, after=3)
    eq, n = same(out, clean)
    print(f"batch SIGKILLed with {done} clips done, started again ({wall:.1f} s): "
          f"poses.json identical to the clean run's: {eq} of {n}")


if __name__ == "__main__":
    main()
