"""VIO-like sparse metric depth: trackers, depth sources, pattern samplers, statistics and pictures.

Start with ``sparsify_frames`` (or ``iter_sparsify`` for long sequences): RGB frames + ground-truth depth
+ K + poses in, one ``SparseFrame`` per frame out.
"""

from visynth.sim.sparse.depth import DEPTH_SOURCES, DepthContext, DepthSource, PointDepths, make_depth_source
from visynth.sim.sparse.patterns import SAMPLERS, SampledPixels, sample_pattern
from visynth.sim.sparse.sparsify import (
    PATTERNS,
    SAMPLED_PATTERNS,
    TRACKED_PATTERNS,
    FrameIssue,
    SparseFrame,
    SparsifySpec,
    count_issues,
    iter_sparsify,
    sparsify_frames,
)
from visynth.sim.sparse.stats import FrameStats, frame_stats
from visynth.sim.sparse.trackers import (
    TRACKERS,
    TrackedFrame,
    VinsParams,
    VinsTracker,
    XivoParams,
    XivoTracker,
    make_tracker,
)

__all__ = [
    "DEPTH_SOURCES",
    "DepthContext",
    "DepthSource",
    "FrameIssue",
    "FrameStats",
    "PATTERNS",
    "PointDepths",
    "SAMPLED_PATTERNS",
    "SAMPLERS",
    "SampledPixels",
    "SparseFrame",
    "SparsifySpec",
    "TRACKED_PATTERNS",
    "TRACKERS",
    "TrackedFrame",
    "VinsParams",
    "VinsTracker",
    "XivoParams",
    "XivoTracker",
    "count_issues",
    "frame_stats",
    "iter_sparsify",
    "make_depth_source",
    "make_tracker",
    "sample_pattern",
    "sparsify_frames",
]
