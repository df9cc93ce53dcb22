"""Readers of public hand data sets used to measure handtrack on real video."""

from .ti1k import Ti1kClip, find_ti1k, load_clip, ti1k_clips

__all__ = ["Ti1kClip", "find_ti1k", "load_clip", "ti1k_clips"]
