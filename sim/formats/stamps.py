"""Exported time stamps and the file names made from them: the one place that turns a sequence's clock
(seconds from 0) into what third-party tools read.

A sequence's clock starts at 0, which real tools misread: ROS takes a zero stamp for "unset", Kalibr's
``kalibr_bagcreater`` splits a name into ``sec = name[:-9]`` and ``nsec = name[-9:]`` (so it needs >= 10
digits), and KBNet's VOID set-up and ``kalibr_bagcreater`` sort names as strings (so they must all have
one width). Exports therefore add a fixed epoch offset (default :data:`EPOCH_OFFSET_NS`, a 2023 wall-clock
instant, as EuRoC's 2014 stamps are), and names are fixed-width:

* EuRoC / Kalibr image names: the nanosecond stamp, zero-padded to 19 digits (EuRoC's own width);
* VOID names: seconds with 4 decimals, the seconds zero-padded to 10 digits (the VOID release's form,
  e.g. ``1552097915.5257``).
"""

from __future__ import annotations

import numpy as np

from visynth.base.errors import InputError

EPOCH_OFFSET_NS = 1_700_000_000_000_000_000  # 2023-11-14T22:13:20Z; every exported stamp has 19 digits
MIN_STAMP_NS = 1_000_000_000  # 1 s: below it ROS reads "unset"/garbage and names have < 10 digits
NAME_DIGITS = 19  # int64 nanoseconds never need more
VOID_SECOND_DIGITS = 10
VOID_DECIMALS = 4


def stamps_ns(times_s, offset_ns: int = EPOCH_OFFSET_NS) -> np.ndarray:
    """Seconds on the sequence clock -> int64 exported nanoseconds (rounded to the nearest ns, then offset)."""
    return np.rint(np.asarray(times_s, dtype=np.float64) * 1e9).astype(np.int64) + np.int64(offset_ns)


def check_offset(first_ns: int, offset_ns: int) -> None:
    """Refuse an offset that puts an exported stamp below 1 s (ROS's unset zero, names under 10 digits)."""
    if first_ns < MIN_STAMP_NS:
        raise InputError(
            f"--time-offset-ns {offset_ns} puts the first exported stamp at {first_ns} ns; stamps must "
            f"be >= {MIN_STAMP_NS} ns (1 s): ROS reads 0 as 'unset' and kalibr_bagcreater needs names "
            f"of >= 10 digits (the default offset is {EPOCH_OFFSET_NS})"
        )


def euroc_name(ns: int) -> str:
    """An image file stem: the nanosecond stamp, zero-padded to 19 digits."""
    return f"{int(ns):0{NAME_DIGITS}d}"


def void_name(ns: int) -> str:
    """A VOID file stem: seconds with 4 decimals (rounded), the seconds zero-padded to 10 digits."""
    unit = 10 ** (9 - VOID_DECIMALS)
    q = (int(ns) + unit // 2) // unit
    return f"{q // 10**VOID_DECIMALS:0{VOID_SECOND_DIGITS}d}.{q % 10**VOID_DECIMALS:0{VOID_DECIMALS}d}"
