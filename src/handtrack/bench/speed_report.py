"""The tables and the figure of ``handtrack bench --speed`` (:mod:`handtrack.bench.speed`).

:func:`speed_markdown` gives the Markdown tables of :func:`~handtrack.bench.speed.run_speed`'s
rows, with the load average beside them, and :func:`plot_speed` the time per frame against
image size and against length; :func:`write_speed_report` writes both with the rows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .report import json_ready, markdown_table

__all__ = ["plot_speed", "speed_markdown", "write_speed_report"]

_NAN = float("nan")


def _f(v: float, digits: int = 1) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def _stage_cells(row: dict, stages: list) -> list[str]:
    """A row's ms per frame of each stage, ``-`` where it has none."""
    return [_f(row["stage_ms"].get(s, _NAN)) for s in stages]


def _load_cell(row: dict) -> str:
    """A row's 1-minute load average before -> after its run."""
    return f"{row['load'][0]:.1f}-{row['load_after'][0]:.1f}" if row["load"] else "-"


def speed_markdown(result: dict) -> str:
    """The speed tables (Markdown) with the load average beside them."""
    main = result["clicks"] + result["detector"]
    stages = list(dict.fromkeys(k for r in main + result["sizes"] + result["lengths"]
                                for k in r["stage_ms"]))
    header = ["mode", "input", "frames", "cores", "overlay", "start-up s",
              "whole command ms/frame", "fps", "CPU ms/frame", "tracking thread fps",
              *[f"{s} ms" for s in stages], "overlay thread ms", "detector alone fps",
              "fps / detector alone", "peak RSS MB", "load avg 1 min"]

    def cells(r):
        return [r["mode"], r["input"], str(r["frames"]), r["cores"],
                "on" if r["overlay"] else "off", _f(r["startup_s"], 2), _f(r["whole_ms"]),
                _f(r["whole_fps"]), _f(r["cpu_ms"]), _f(r["thread_fps"]),
                *_stage_cells(r, stages), _f(r["overlay_ms"]), _f(r["detector_fps"]),
                _f(r["ratio"], 2), _f(r["peak_rss_mb"], 0), _load_cell(r)]

    la, lb = result["load_start"], result["load_end"]
    parts = [f"Load average (1, 5, 15 min): {la[0]:.2f}, {la[1]:.2f}, {la[2]:.2f} at the start, "
             f"{lb[0]:.2f}, {lb[1]:.2f}, {lb[2]:.2f} at the end; the last column is each "
             "run's 1-minute load before -> after it (a shared machine: noisy figures).", "",
             "The detector alone (`handtrack detect`: MediaPipe Hands' two networks in its "
             "tracking pipeline, decode included) is measured in this run on the same frames "
             "and cores. No MediaPipe Hands run is in this bench: no figure here is "
             "MediaPipe's own.", ""]
    if main:
        parts += ["### Whole command, per frame after start-up", "",
                  markdown_table(header, [cells(r) for r in main], "lllll" + "r" * (
                      len(header) - 5)), ""]
    if result["sizes"]:
        h2 = ["image size", "focal px", "hand px (diagonal)", "frames", "whole command ms/frame",
              "vs 640x480", "CPU ms/frame", "tracking thread fps",
              *[f"{s} ms" for s in stages], "overlay thread ms", "load avg 1 min"]
        body = [[f"{r['size'][0]}x{r['size'][1]}", _f(r["focal_px"]), _f(r["hand_px"], 0),
                 str(r["frames"]), _f(r["whole_ms"]), _f(r["vs_640x480"], 2), _f(r["cpu_ms"]),
                 _f(r["thread_fps"]), *_stage_cells(r, stages), _f(r["overlay_ms"]),
                 _load_cell(r)]
                for r in result["sizes"]]
        parts += ["### Image size (one core, overlay on)", "", markdown_table(h2, body), ""]
    if result["lengths"]:
        h3 = ["frames", "whole command ms/frame", "CPU ms/frame", "tracking thread fps",
              "peak RSS MB", "load avg 1 min"]
        body = [[str(r["frames"]), _f(r["whole_ms"]), _f(r["cpu_ms"]), _f(r["thread_fps"]),
                 _f(r["peak_rss_mb"], 0), _load_cell(r)]
                for r in result["lengths"]]
        parts += ["### Length (one core, overlay on, a sequence played forwards and backwards)",
                  "", markdown_table(h3, body), ""]
    if result.get("detector_skipped"):
        parts += [f"Detector runs skipped: {result['detector_skipped']}.", ""]
    return "\n".join(parts)


def plot_speed(result: dict, path: Path) -> Path:
    """Time per frame against image size and against length (with peak memory)."""
    from .plots import _plt, _save

    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2))
    sz = [r for r in result["sizes"] if r["error"] is None]
    if sz:
        mp = [r["size"][0] * r["size"][1] / 1e6 for r in sz]
        axes[0].plot(mp, [r["whole_ms"] for r in sz], "C0o-", label="whole command")
        axes[0].plot(mp, [1e3 / r["thread_fps"] for r in sz], "C1s--",
                     label="tracking thread")
        axes[0].plot(mp, [r["cpu_ms"] for r in sz], "C2d:", label="CPU, every thread")
        for x, r in zip(mp, sz, strict=True):
            axes[0].annotate(f"{r['size'][0]}x{r['size'][1]}\n{r['vs_640x480']:.2f}x",
                             (x, r["whole_ms"]), fontsize=7, textcoords="offset points",
                             xytext=(4, 4))
        axes[0].set_xlabel("image size (megapixels), hand the same size in pixels")
        axes[0].legend(fontsize=8)
    axes[0].set_ylabel("ms per frame, one core")
    ln = [r for r in result["lengths"] if r["error"] is None]
    if ln:
        n = [r["frames"] for r in ln]
        axes[1].semilogx(n, [r["whole_ms"] for r in ln], "C0o-", label="whole command")
        axes[1].semilogx(n, [r["cpu_ms"] for r in ln], "C2d:", label="CPU, every thread")
        axes[1].legend(fontsize=8, loc="lower left")
        axes[1].set_ylabel("ms per frame, one core")
        twin = axes[1].twinx()
        twin.semilogx(n, [r["peak_rss_mb"] for r in ln], "C3^:", label="peak RSS")
        twin.set_ylabel("peak resident memory (MB)")
        twin.set_ylim(bottom=0.0)
        axes[1].set_xlabel("frames in the input")
    for ax in axes:
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
    la = result["load_start"]
    fig.suptitle(f"handtrack track as a process, from clicks (load average {la[0]:.1f} at the "
                 "start)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def write_speed_report(out: Path, meta: dict, result: dict, figures: list) -> tuple[Path, Path]:
    """Write ``out/speed.json`` and ``out/speed.md`` (the tables, the figures linked).

    Parameters
    ----------
    out : Path
        The bench's folder; the figures are inside it.
    meta : dict
        ``command``, ``code`` (with ``commit``), ``machine`` (with ``cpu``, ``cores``), ...:
        written to the JSON, and the first three named above the tables.
    result : dict
        :func:`~handtrack.bench.speed.run_speed`'s rows.
    figures : list of Path

    Returns
    -------
    json_path, md_path : Path
    """
    from ..io import write_json

    lines = ["# handtrack bench --speed", "", f"`{meta['command']}` at "
             f"{meta['code'].get('commit')}, {meta['machine']['cpu']}, "
             f"{meta['machine']['cores']} cores", "", speed_markdown(result)]
    lines += [f"![{f.stem}]({f.relative_to(out)})" for f in figures]
    json_path = write_json(out / "speed.json", json_ready({"meta": meta, **result}))
    md_path = out / "speed.md"
    md_path.write_text("\n".join(lines) + "\n")
    return json_path, md_path
