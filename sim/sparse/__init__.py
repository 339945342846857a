"""VIO-like sparse metric depth: trackers, depth sources, pattern samplers, statistics and pictures.

Start with ``sparsify_frames`` (or ``iter_sparsify`` for long sequences): RGB frames + ground-truth depth
+ K + poses in, one ``SparseFrame`` per frame out.

The names below are loaded on first use, so a light module of the package (``sim.sparse.spec``: the recipe
grammar and the shared defaults) costs none of the trackers' or the triangulation's imports (cv2, gtsam).
"""

from importlib import import_module

_HOMES = {
    "visynth.sim.sparse.depth": ("DEPTH_SOURCES", "DepthContext", "DepthSource", "PointDepths", "make_depth_source"),
    "visynth.sim.sparse.patterns": ("SAMPLERS", "SampledPixels", "sample_pattern"),
    "visynth.sim.sparse.sparsify": (
        "PATTERNS",
        "SAMPLED_PATTERNS",
        "TRACKED_PATTERNS",
        "FrameIssue",
        "SparseFrame",
        "SparsifySpec",
        "count_issues",
        "iter_sparsify",
        "sparsify_frames",
        "is_recipe",
    ),
    "visynth.sim.sparse.stats": ("FrameStats", "frame_stats"),
    "visynth.sim.sparse.trackers": (
        "TRACKERS",
        "TrackedFrame",
        "VinsParams",
        "VinsTracker",
        "XivoParams",
        "XivoTracker",
        "make_tracker",
    ),
}
_HOME = {name: module for module, names in _HOMES.items() for name in names}
__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(_HOME[name]), name)
