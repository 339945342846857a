"""The sparse recipe grammar and the defaults every layer shares, defined here once.

A recipe is ``PATTERN:POINTS[:SOURCE[:NAME]]``: a tracker (``vins``, ``xivo``, ``truth``) or a sampler
(``uniform``, ``grid``, ...), its point count (a sampler's exact count, a tracker's cap), the depth source
(default ``gt``) and the stored set's name (default ``PATTERN_POINTS_SOURCE``). ``vio:POINTS[:NAME]`` is short
for ``vins:POINTS:vio`` (default name ``vio_POINTS``). Commands (``--sparse``), dataset configs, training
sources and evaluation all parse it with ``parse_spec``; ``sparsify.is_recipe`` tells a recipe from a stored
set's name (it needs the pattern tables, which import this module).

``VALID_RANGE_M`` and ``MIN_VALID_POINTS`` are VI-Depth's: its pipeline asserts at least 3 sparse points
between 0.2 and 5 m in every VOID frame. The sparse statistics count frames below it; training's alignment
uses the same numbers.
"""

from __future__ import annotations

from typing import NamedTuple

from visynth.base.errors import InputError

DEFAULT_POINTS = 150  # VINS-Mono's feature cap; VOID's sparsest density
VOID_DENSITIES = (150, 500, 1500)  # VOID's caps (not typical counts)
VALID_RANGE_M = (0.2, 5.0)  # VI-Depth's valid sparse depth on VOID, metres
MIN_VALID_POINTS = 3  # VI-Depth asserts at least this many sparse points in VALID_RANGE_M


class Recipe(NamedTuple):
    name: str
    pattern: str
    points: int
    source: str


def parse_spec(text: str, where: str = "--sparse") -> Recipe:
    """``PATTERN:POINTS[:SOURCE[:NAME]]`` (or ``vio:POINTS[:NAME]``) -> (name, pattern, points, source). Only the
    form is checked here; the pattern and source names are checked by ``SparsifySpec``."""
    parts = str(text).split(":")
    if parts[0] == "vio":
        if len(parts) < 2 or len(parts) > 3:
            raise InputError(f"{where} {text!r}: expected vio:POINTS[:NAME], e.g. vio:150")
        _, pattern, points, _ = parse_spec(f"vins:{parts[1]}:vio", where)
        return Recipe((parts[2] if len(parts) > 2 and parts[2] else f"vio_{points}"), pattern, points, "vio")
    if len(parts) < 2 or len(parts) > 4 or not parts[0]:
        raise InputError(f"{where} {text!r}: expected PATTERN:POINTS[:SOURCE[:NAME]], e.g. vins:{DEFAULT_POINTS}:gt")
    try:
        points = int(parts[1])
    except ValueError:
        raise InputError(f"{where} {text!r}: POINTS must be an integer, got {parts[1]!r}") from None
    source = parts[2] if len(parts) > 2 and parts[2] else "gt"
    name = parts[3] if len(parts) > 3 and parts[3] else f"{parts[0]}_{points}_{source}"
    return Recipe(name, parts[0], points, source)
