"""The tables and the figure of ``handtrack bench --speed`` (:mod:`handtrack.bench.speed`).

:func:`speed_markdown` gives the Markdown tables of :func:`~handtrack.bench.speed.run_speed`'s
rows, with the load average beside them (and, with ``--against-mediapipe``, the table of
handtrack beside MediaPipe Hands), and :func:`plot_speed` the time per frame against image
size and against length and the fps beside MediaPipe's; :func:`write_speed_report` writes
both with the rows; :func:`progress_line` is a row as the bench prints it when measured.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .report import json_ready, markdown_table

__all__ = ["plot_speed", "progress_line", "speed_markdown", "write_speed_report"]

_NAN = float("nan")


def _f(v: float, digits: int = 1) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def _stage_cells(row: dict, stages: list) -> list[str]:
    """A row's ms per frame of each stage, ``-`` where it has none."""
    return [_f(row["stage_ms"].get(s, _NAN)) for s in stages]


def _load_cell(row: dict) -> str:
    """A row's 1-minute load average before -> after its run."""
    return f"{row['load'][0]:.1f}-{row['load_after'][0]:.1f}" if row["load"] else "-"


def _hands(cell: dict) -> str:
    """MediaPipe's ``max_num_hands`` as a label (handtrack tracks one hand)."""
    return "1" if cell["hands"] == 1 else f"{cell['hands']} (handtrack: 1)"


def progress_line(row: dict) -> str:
    """A row as one progress line."""
    line = (f"  {row['mode']:<9} {row['input']:<28} {row['cores']:<10} "
            f"overlay {'on ' if row['overlay'] else 'off'} {row['whole_ms']:7.1f} ms/frame "
            f"({row['whole_fps']:5.1f} fps, thread {row['thread_fps']:5.1f}), detector alone "
            f"{row['detector_fps']:5.1f} fps, load {row['load'][0]:.1f}")
    for c in row.get("mediapipe", []):
        line += (f"; MediaPipe (max_num_hands {c['hands']}) {c['fps']:5.1f} fps, ratio "
                 f"{c['ratio']:.2f}" + (f" FAILED: {c['error']}" if c["error"] else ""))
    return line


def _main_table(main: list[dict], stages: list) -> str:
    """The whole command's rows, MediaPipe's fps (its first ``max_num_hands``) where run."""
    against = any(r.get("mediapipe") for r in main)
    mp = ["MediaPipe fps", "fps / MediaPipe"] if against else []
    header = ["mode", "input", "frames", "cores", "overlay", "start-up s",
              "whole command ms/frame", "fps", "CPU ms/frame", "tracking thread fps",
              *[f"{s} ms" for s in stages], "overlay thread ms", "detector alone fps",
              "fps / detector alone", *mp, "peak RSS MB", "load avg 1 min"]

    def cells(r):
        first = (r.get("mediapipe") or [{"fps": _NAN, "ratio": _NAN}])[0]
        return [r["mode"], r["input"], str(r["frames"]), r["cores"],
                "on" if r["overlay"] else "off", _f(r["startup_s"], 2), _f(r["whole_ms"]),
                _f(r["whole_fps"]), _f(r["cpu_ms"]), _f(r["thread_fps"]),
                *_stage_cells(r, stages), _f(r["overlay_ms"]), _f(r["detector_fps"]),
                _f(r["ratio"], 2), *([_f(first["fps"]), _f(first["ratio"], 2)] if mp else []),
                _f(r["peak_rss_mb"], 0), _load_cell(r)]

    return markdown_table(header, [cells(r) for r in main], "lllll" + "r" * (len(header) - 5))


def _mediapipe_table(rows: list[dict]) -> str:
    """Each row beside each of its MediaPipe runs: both fps, both start-ups, the ratio.

    The last ratio is the same from CPU time a frame (MediaPipe's over handtrack's), which a
    busy core changes less than the wall time.
    """
    header = ["mode", "input", "frames", "cores", "overlay", "handtrack start-up s",
              "handtrack fps", "handtrack CPU ms/frame", "MediaPipe max_num_hands",
              "MediaPipe start-up s", "MediaPipe fps", "MediaPipe CPU ms/frame",
              "MediaPipe frames with a hand", "handtrack / MediaPipe (fps)",
              "the same from CPU ms", "load avg 1 min (handtrack, MediaPipe)"]
    body = [[r["mode"], r["input"], str(r["frames"]), r["cores"],
             "on" if r["overlay"] else "off", _f(r["startup_s"], 2), _f(r["whole_fps"]),
             _f(r["cpu_ms"]), _hands(c), _f(c["startup_s"], 2),
             _f(c["fps"]) if c["error"] is None else "failed", _f(c["cpu_ms"]),
             str(c["with_hand"]), _f(c["ratio"], 2),
             _f(c["cpu_ms"] / r["cpu_ms"] if r["cpu_ms"] > 0 else _NAN, 2),
             f"{_load_cell(r)}, {_load_cell(c)}"]
            for r in rows for c in r["mediapipe"]]
    return markdown_table(header, body, "lllll" + "r" * (len(header) - 5))


def _mediapipe_note(side: dict | None) -> list[str]:
    """What the MediaPipe columns count, or the one line that says there are none."""
    if side is None:
        return ["No MediaPipe Hands run is in this table (`--against-mediapipe PYTHON` runs "
                "it beside each row, on the same frames and core).", ""]
    v = side["versions"]
    return [f"**Beside MediaPipe Hands {v['mediapipe']}** (`{side['python']}`: Python "
            f"{v['python']}, NumPy {v['numpy']}, OpenCV {v['opencv']}; the legacy solutions "
            "API in tracking mode, `model_complexity=1`), in this run, on the same frames and "
            "cores, run right after each handtrack run (handtrack, MediaPipe, handtrack, ...). "
            "handtrack's fps is the whole command's: (wall - start-up wall) / (frames - 1), "
            "start-up the same command with `--max-frames 1` (Python, imports, networks, the "
            "first frame and the initial fit). MediaPipe's is the frames after the first over "
            "their decode and `process`, inside its process; its start-up is its imports, its "
            "graph and the first frame (where it loads its models). The ratio is handtrack's "
            "fps over MediaPipe's; the TI1K rows pooled add the clips' frames and seconds. "
            "handtrack tracks one hand; with `max_num_hands` 2 MediaPipe runs its palm "
            "detector on every frame that shows fewer than two hands.", ""]


def speed_markdown(result: dict) -> str:
    """The speed tables (Markdown) with the load average beside them."""
    main = result["clicks"] + result["detector"]
    stages = list(dict.fromkeys(k for r in main + result["sizes"] + result["lengths"]
                                for k in r["stage_ms"]))
    la, lb = result["load_start"], result["load_end"]
    parts = [f"Load average (1, 5, 15 min): {la[0]:.2f}, {la[1]:.2f}, {la[2]:.2f} at the start, "
             f"{lb[0]:.2f}, {lb[1]:.2f}, {lb[2]:.2f} at the end; the last column is each "
             "run's 1-minute load before -> after it (a shared machine: noisy figures).", "",
             "The detector alone (`handtrack detect`: MediaPipe Hands' two networks on LiteRT "
             "in handtrack's rewrite of MediaPipe's tracking pipeline, decode included) is "
             "measured in this run on the same frames and cores.", "",
             *_mediapipe_note(result.get("mediapipe"))]
    if main:
        parts += ["### Whole command, per frame after start-up", "", _main_table(main, stages),
                  ""]
    beside = [r for r in result["clicks"] + result["detector_clips"] + result["detector"]
              if r.get("mediapipe")]
    if beside:
        parts += ["### Beside MediaPipe Hands (same frames, same cores, alternating)", "",
                  _mediapipe_table(beside), ""]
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


def _plot_sizes(ax, rows: list[dict]) -> None:
    """Time per frame against image size, the hand the same size in pixels."""
    mp = [r["size"][0] * r["size"][1] / 1e6 for r in rows]
    ax.plot(mp, [r["whole_ms"] for r in rows], "C0o-", label="whole command")
    ax.plot(mp, [1e3 / r["thread_fps"] for r in rows], "C1s--", label="tracking thread")
    ax.plot(mp, [r["cpu_ms"] for r in rows], "C2d:", label="CPU, every thread")
    for x, r in zip(mp, rows, strict=True):
        ax.annotate(f"{r['size'][0]}x{r['size'][1]}\n{r['vs_640x480']:.2f}x",
                    (x, r["whole_ms"]), fontsize=7, textcoords="offset points", xytext=(4, 4))
    ax.set_xlabel("image size (megapixels), hand the same size in pixels")
    ax.set_ylabel("ms per frame, one core")
    ax.legend(fontsize=8)


def _plot_lengths(ax, rows: list[dict]) -> None:
    """Time per frame and peak memory against the input's length."""
    n = [r["frames"] for r in rows]
    ax.semilogx(n, [r["whole_ms"] for r in rows], "C0o-", label="whole command")
    ax.semilogx(n, [r["cpu_ms"] for r in rows], "C2d:", label="CPU, every thread")
    ax.legend(fontsize=8, loc="lower left")
    ax.set_ylabel("ms per frame, one core")
    twin = ax.twinx()
    twin.semilogx(n, [r["peak_rss_mb"] for r in rows], "C3^:", label="peak RSS")
    twin.set_ylabel("peak resident memory (MB)")
    twin.set_ylim(bottom=0.0)
    ax.set_xlabel("frames in the input")


def _plot_mediapipe(ax, rows: list[dict]) -> None:
    """The whole command's fps beside MediaPipe's on the same frames, the ratio written."""
    hands = [c["hands"] for c in rows[0]["mediapipe"]]
    y = np.arange(len(rows))
    height = 0.8 / (1 + len(hands))
    ax.barh(y, [r["whole_fps"] for r in rows], height, color="C0",
            label="handtrack, whole command")
    for k, h in enumerate(hands):
        fps = [r["mediapipe"][k]["fps"] for r in rows]
        ax.barh(y + (k + 1) * height, fps, height, color=f"C{k + 1}",
                label=f"MediaPipe Hands, max_num_hands {h}")
        for yi, r in zip(y, rows, strict=True):
            ratio = r["mediapipe"][k]["ratio"]
            if np.isfinite(ratio):
                ax.annotate(f"{ratio:.2f}x", (r["mediapipe"][k]["fps"], yi + (k + 1) * height),
                            fontsize=7, va="center", textcoords="offset points", xytext=(3, 0))
    ax.set_yticks(y + 0.4 - height / 2, [f"{r['mode']} {r['input']}\n{r['cores']}, overlay "
                                         f"{'on' if r['overlay'] else 'off'}" for r in rows],
                  fontsize=7)
    ax.invert_yaxis()
    top = np.nanmax([[r["whole_fps"], *(c["fps"] for c in r["mediapipe"])] for r in rows])
    ax.set_xlim(0.0, 1.2 * top if np.isfinite(top) else None)
    ax.set_xlabel("fps after start-up (label: handtrack / MediaPipe)")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.22), ncol=2)


def plot_speed(result: dict, path: Path) -> Path:
    """Time per frame against image size and length; the fps beside MediaPipe's where run.

    A panel for each of the three that has rows; the first two when none has.
    """
    from .plots import _plt, _save

    ok = {"sizes": [r for r in result["sizes"] if r["error"] is None],
          "lengths": [r for r in result["lengths"] if r["error"] is None],
          "mediapipe": [r for r in result["clicks"] + result["detector"] if r.get("mediapipe")]}
    panels = [k for k, rows in ok.items() if rows] or ["sizes", "lengths"]
    bars = sum(1 + len(r["mediapipe"]) for r in ok["mediapipe"])
    plt = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), max(3.2, 0.22 * bars)),
                             squeeze=False)
    draw = {"sizes": _plot_sizes, "lengths": _plot_lengths, "mediapipe": _plot_mediapipe}
    for ax, key in zip(axes[0], panels, strict=True):
        if ok[key]:
            draw[key](ax, ok[key])
        if key != "mediapipe":
            ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
    la = result["load_start"]
    fig.suptitle(f"handtrack track as a process (load average {la[0]:.1f} at the start)",
                 fontsize=10)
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
