"""Temporal global alignment: causal (online) scale and shift over a sequence, as a robot would run it.

GA fits each frame alone (training.align): ``1/d = s * z + t`` from the frame's own sparse points, so s and t
flicker with the points a tracker happens to hold. ``ScaleShiftFilter`` keeps one state per sequence,
``(log s, t)``, and moves it toward each frame's own fit by a first-order (exponential) filter with time
constant ``tau_s``: ``x <- x + (1 - exp(-dt / tau_s)) (fit - x)``. It reads only the past, so it runs online.
A frame whose own fit is degenerate leaves the state as it is (and stays degenerate, so per-frame and temporal
GA are scored on the same frames). The first frame of a sequence takes its own fit.

The ``--temporal-ga`` grammar: ``none`` (per-frame GA) or ``filter[:TAU_S]`` (default 0.5 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from visynth.base.errors import InputError
from visynth.training.align import AlignStatus, GlobalAlignment

DEFAULT_TAU_S = 0.5


@dataclass(frozen=True)
class TemporalGA:
    """Settings of temporal GA (recorded in results): ``mode`` 'none' or 'filter', and its time constant."""

    mode: str = "none"
    tau_s: float = DEFAULT_TAU_S

    def __post_init__(self) -> None:
        if self.mode not in ("none", "filter"):
            raise InputError(f"--temporal-ga: mode must be none or filter, got {self.mode!r}")
        if not (isinstance(self.tau_s, (int, float)) and math.isfinite(self.tau_s) and self.tau_s > 0):
            raise InputError(f"--temporal-ga: the time constant must be a number of seconds > 0, got {self.tau_s!r}")

    @classmethod
    def parse(cls, text: str | None) -> "TemporalGA":
        if text is None or str(text) == "none":
            return cls()
        mode, _, value = str(text).partition(":")
        if mode != "filter":
            raise InputError(f"--temporal-ga {text!r}: expected none or filter[:TAU_S], e.g. filter:0.5")
        if not value:
            return cls("filter")
        try:
            tau = float(value)
        except ValueError:
            raise InputError(f"--temporal-ga {text!r}: TAU_S must be a number of seconds, e.g. filter:0.5") from None
        return cls("filter", tau)

    @property
    def enabled(self) -> bool:
        return self.mode != "none"

    @property
    def text(self) -> str:
        return "none" if not self.enabled else f"{self.mode}:{self.tau_s:g}"

    def to_dict(self) -> dict:
        return {"mode": self.mode, "tau_s": self.tau_s if self.enabled else None, "causal": True}

    def make(self) -> "ScaleShiftFilter | None":
        return ScaleShiftFilter(self.tau_s) if self.enabled else None


class ScaleShiftFilter:
    """One online filter state per sequence (see the module docstring)."""

    def __init__(self, tau_s: float = DEFAULT_TAU_S) -> None:
        TemporalGA("filter", tau_s)  # validates
        self.tau_s = float(tau_s)
        self._sequence: str | None = None
        self._time: float | None = None
        self._state: np.ndarray | None = None  # (log s, t)

    def reset(self) -> None:
        self._sequence = self._time = self._state = None

    def update(self, sequence: str, time_s: float, fit: GlobalAlignment) -> GlobalAlignment:
        """This frame's fit -> the filtered one (same n_points and status)."""
        if sequence != self._sequence:
            self.reset()
            self._sequence = sequence
        ok = int(fit.status) == AlignStatus.OK and float(fit.scale) > 0
        if not ok:
            return fit
        measured = np.array([math.log(float(fit.scale)), float(fit.shift)])
        if self._state is None:
            self._state = measured
        else:
            dt = float(time_s) - float(self._time)
            if not dt > 0:
                raise InputError(f"temporal GA: times of {sequence} must increase, got {self._time} then {time_s}")
            self._state = self._state + (1.0 - math.exp(-dt / self.tau_s)) * (measured - self._state)
        self._time = float(time_s)
        return GlobalAlignment(
            scale=np.asarray(math.exp(self._state[0])),
            shift=np.asarray(self._state[1]),
            n_points=np.asarray(fit.n_points),
            status=np.asarray(fit.status),
        )
