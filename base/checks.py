"""The value checks several packages share, each written once: a whole number at least some minimum, a positive
(or non-negative) number, and an image size. Each raises InputError naming the setting (``what``) and what was
expected.

One size syntax everywhere: ``HxW``, height first, as the configs' ``train_size: [H, W]`` and numpy's shapes
read (480x640 is a VGA frame).
"""

from __future__ import annotations

import math
import re
from typing import Any

from visynth.base.errors import InputError

SIZE_SYNTAX = "HxW (height x width, e.g. 480x640)"


def positive_int(value: Any, what: str, minimum: int = 1) -> int:
    """``value`` when it is an integer >= ``minimum`` (a bool is not: YAML's ``yes`` is no count)."""
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise InputError(f"{what}: expected an integer >= {minimum}, got {value!r}")
    return value


def positive_number(value: Any, what: str, allow_zero: bool = False) -> float:
    """``value`` as a float when it is a finite number > 0 (>= 0 with ``allow_zero``)."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or not (value >= 0 if allow_zero else value > 0):
        raise InputError(f"{what}: expected a number {'>=' if allow_zero else '>'} 0, got {value!r}")
    return float(value)


def parse_size(text: Any, what: str, multiple: int = 1) -> tuple[int, int]:
    """``"HxW"`` -> ``(H, W)``, both positive (and multiples of ``multiple``); anything else is one message that
    names the syntax."""
    found = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    size = (int(found.group(1)), int(found.group(2))) if found else None
    if size is None or min(size) == 0 or any(v % multiple for v in size):
        also = f", both multiples of {multiple}" if multiple > 1 else ""
        raise InputError(f"{what} {text!r}: expected {SIZE_SYNTAX}{also}")
    return size
