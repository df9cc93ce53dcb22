"""The progress bar of the long commands (``track``, ``detect``, ``demo``)."""

from __future__ import annotations

import sys

__all__ = ["stderr_progress"]


def stderr_progress(total: int | None):
    """A tqdm progress bar with the running fps on stderr (only on an interactive terminal)."""
    if not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=total, unit="frame", file=sys.stderr, dynamic_ncols=True, leave=False)

    def update(done: int, fps: float) -> None:
        bar.n = done
        bar.set_postfix_str(f"{fps:5.1f} fps", refresh=False)
        bar.refresh()

    return update, bar.close
