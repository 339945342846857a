"""Temporal global alignment: causal (online) scale and shift over a sequence, as a robot would run it.

GA fits each frame alone (training.align): ``1/d = s * z + t`` from the frame's own sparse points, so s and t
flicker with the points a tracker happens to hold. Both filters here keep one state per sequence, read only
the past (so they run online), and leave a frame whose own fit is degenerate degenerate (so per-frame and
temporal GA are scored on the same frames); the first frame of a sequence takes its own fit. A fit with a
scale <= 0 (inverted: the points disagree with the monocular map) is held against the past state.

- ``filter[:TAU_S]`` (``ExponentialFilter``): a first-order filter on ``(log s, t)`` toward each frame's own fit,
  ``x <- x + (1 - exp(-dt / TAU_S)) (fit - x)``.
- ``kalman[:Q]`` (``KalmanFilter``): a Kalman filter on ``(s, t)`` whose measurement is the frame's points
  themselves: the least-squares information ``A^T A / sigma^2`` (``A = [z 1]``, sigma^2 the frame's own residual
  variance; one frame counts as at most ``MAX_EFFECTIVE_POINTS`` independent points, since its points share
  their errors) against the prediction, whose covariance grows by ``Q^2 dt`` per second in relative scale and
  ``(Q s mean(z))^2 dt`` in shift. A frame with many well-spread points moves the state; a direction its points
  leave loose (the shift, when they sit at one depth) is held by the past.

- ``window[:N]`` (``WindowGA``): scale and shift fitted by least squares over a causal window of the last N
  frames' sparse points: each earlier frame's points (back-projected with their own sparse depth) are carried
  into the current frame by the VIO's relative pose ``T_vio,t^-1 T_vio,k`` (the VIO's own estimate, never the
  ground truth: the trajectory beside the stored sparse set, training.sources.vio_trajectory), and paired with
  the current monocular map at the pixel they land on (bilinear) and their carried inverse depth. A point that
  lands outside the image or behind the camera is dropped, and so is one further than ``GATE_SIGMAS`` robust sd
  (1.4826 MAD) of the frame's own residuals from the frame's own fit (a VIO pose gone wrong in its warm-up, an
  occluder now in front of the point); a frame without a VIO pose neither carries nor is carried. A pooled fit
  with a scale <= 0 gives the frame's own fit.

The ``--temporal-ga`` grammar: ``none`` (per-frame GA), ``filter[:TAU_S]`` (default 0.5 s), ``kalman[:Q]``
(default 0.05 per sqrt(s)) or ``window[:N]`` (default 10 frames, N >= 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from visynth.base.errors import InputError
from visynth.training.align import AlignStatus, GlobalAlignment, fit_points

DEFAULTS = {"filter": 0.5, "kalman": 0.05, "window": 10}
# One frame's points share their errors (the tracker's, the VIO's scale), so their least-squares information is
# worth at most this many independent points: without the cap, a frame of 150 points would all but overrule the past.
MAX_EFFECTIVE_POINTS = 10
GRAMMAR = "none | filter[:TAU_S] | kalman[:Q] | window[:N]"
GATE_SIGMAS = 3.0  # window: a carried point further than this from the frame's own fit (robust sd) is left out


@dataclass(frozen=True)
class TemporalGA:
    """Settings of temporal GA (recorded in results): ``mode`` none | filter | kalman | window and its one
    parameter (filter: the time constant in seconds; kalman: the process noise per sqrt(second); window: the
    frames pooled, the current one included)."""

    mode: str = "none"
    value: float | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("none", *DEFAULTS):
            raise InputError(f"--temporal-ga: mode must be one of {GRAMMAR}, got {self.mode!r}")
        if self.mode == "none":
            return
        if self.value is None:
            object.__setattr__(self, "value", DEFAULTS[self.mode])
        value = self.value
        if self.mode == "window":
            whole = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            if not (whole and value == int(value) and value >= 2):
                raise InputError(f"--temporal-ga window: expected a whole number of frames >= 2, got {value!r}")
            object.__setattr__(self, "value", int(value))
            return
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise InputError(f"--temporal-ga {self.mode}: the parameter must be a number > 0, got {value!r}")

    @classmethod
    def parse(cls, text: str | None) -> "TemporalGA":
        if text is None or str(text) == "none":
            return cls()
        mode, _, value = str(text).partition(":")
        if mode not in DEFAULTS:
            raise InputError(f"--temporal-ga {text!r}: expected {GRAMMAR}, e.g. kalman:0.2")
        if not value:
            return cls(mode)
        try:
            number = float(value)
        except ValueError:
            raise InputError(f"--temporal-ga {text!r}: the parameter must be a number, e.g. {mode}:0.5") from None
        return cls(mode, number)

    @property
    def enabled(self) -> bool:
        return self.mode != "none"

    @property
    def text(self) -> str:
        return "none" if not self.enabled else f"{self.mode}:{self.value:g}"

    @property
    def needs_frame(self) -> bool:
        """Whether the filter reads the frame itself (``WindowFrame``: its monocular map, K and VIO pose)."""
        return self.mode == "window"

    def to_dict(self) -> dict:
        meaning = {"filter": "tau_s", "kalman": "process_noise_per_sqrt_s", "window": "frames"}.get(self.mode)
        out = {"mode": self.mode, "text": self.text, meaning or "value": self.value, "causal": True}
        if self.mode == "window":
            out["poses"] = "vio"  # earlier frames' points are carried by the VIO's relative poses
        return out

    def make(self) -> "ExponentialFilter | KalmanFilter | WindowGA | None":
        if self.mode == "filter":
            return ExponentialFilter(self.value)
        if self.mode == "kalman":
            return KalmanFilter(self.value)
        if self.mode == "window":
            return WindowGA(self.value)
        return None


class _OnlineFilter:
    """One state per sequence; ``update(sequence, time_s, fit, z, v)`` is the ``fit_filter`` of
    training.inputs.align_and_scaffold (with the sequence and time bound first)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._sequence: str | None = None
        self._time: float | None = None
        self._state: np.ndarray | None = None

    def state_dict(self) -> dict:
        """What carries the filter from one call to the next (`visynth infer --ga-state`), JSON-ready."""
        cov = getattr(self, "_cov", None)
        return {
            "sequence": self._sequence,
            "time_s": self._time,
            "state": None if self._state is None else [float(x) for x in self._state],
            "cov": None if cov is None else np.asarray(cov).tolist(),
        }

    def load_state(self, state: dict, where: str) -> None:
        try:
            self._sequence = state["sequence"]
            self._time = None if state["time_s"] is None else float(state["time_s"])
            self._state = None if state["state"] is None else np.asarray(state["state"], np.float64).reshape(2)
            if hasattr(self, "_cov"):
                self._cov = None if state["cov"] is None else np.asarray(state["cov"], np.float64).reshape(2, 2)
        except (KeyError, TypeError, ValueError) as error:
            raise InputError(f"{where}: not a temporal GA state ({error})") from None
        if (self._state is None) != (self._time is None) or (
            hasattr(self, "_cov") and (self._cov is None) != (self._state is None)
        ):
            raise InputError(f"{where}: not a temporal GA state (state, time and covariance go together)")

    def _dt(self, sequence: str, time_s: float) -> float:
        dt = float(time_s) - float(self._time)
        if not dt > 0:
            raise InputError(f"temporal GA: times of {sequence} must increase, got {self._time} then {time_s}")
        return dt

    def update(
        self, sequence: str, time_s: float, fit: GlobalAlignment, z=None, v=None, pixels=None, frame=None
    ) -> GlobalAlignment:
        if sequence != self._sequence:
            self.reset()
            self._sequence = sequence
        if int(fit.status) != AlignStatus.OK:
            return fit
        if not float(fit.scale) > 0 and self._state is None:
            return fit  # an inverted fit with nothing to hold: as per-frame GA
        scale, shift = self._step(sequence, float(time_s), fit, z, v)
        self._time = float(time_s)
        return GlobalAlignment(
            scale=np.asarray(scale), shift=np.asarray(shift), n_points=np.asarray(fit.n_points), status=fit.status
        )


class ExponentialFilter(_OnlineFilter):
    """``filter:TAU_S`` (module docstring)."""

    def __init__(self, tau_s: float = DEFAULTS["filter"]) -> None:
        TemporalGA("filter", tau_s)  # validates
        self.tau_s = float(tau_s)
        super().__init__()

    def _step(self, sequence, time_s, fit, z, v):
        if not float(fit.scale) > 0:  # an inverted fit: hold the state
            return math.exp(self._state[0]), self._state[1]
        measured = np.array([math.log(float(fit.scale)), float(fit.shift)])
        if self._state is None:
            self._state = measured
        else:
            gain = 1.0 - math.exp(-self._dt(sequence, time_s) / self.tau_s)
            self._state = self._state + gain * (measured - self._state)
        return math.exp(self._state[0]), self._state[1]


class KalmanFilter(_OnlineFilter):
    """``kalman:Q`` (module docstring): state (s, t) with covariance P."""

    def __init__(self, process_noise: float = DEFAULTS["kalman"]) -> None:
        TemporalGA("kalman", process_noise)  # validates
        self.q = float(process_noise)
        super().__init__()

    def reset(self) -> None:
        super().reset()
        self._cov: np.ndarray | None = None

    def _step(self, sequence, time_s, fit, z, v):
        if z is None or v is None:
            raise InputError("temporal GA kalman: needs the frame's points (training.inputs.align_and_scaffold)")
        z = np.asarray(z, np.float64).ravel()
        v = np.asarray(v, np.float64).ravel()
        A = np.column_stack([z, np.ones_like(z)])
        residual = v - A @ np.array([float(fit.scale), float(fit.shift)])
        # the frame's own residual variance (n - 2 degrees of freedom), floored so a perfect fit is not absolute
        sigma2 = max(float(residual @ residual) / max(len(z) - 2, 1), (1e-3 * float(np.mean(np.abs(v)))) ** 2)
        weight = min(1.0, MAX_EFFECTIVE_POINTS / len(z)) / sigma2
        information = A.T @ A * weight
        if self._state is None:
            self._state = np.array([float(fit.scale), float(fit.shift)])
            self._cov = np.linalg.inv(information)
        else:
            prior_state, prior_cov = self._state.copy(), self._cov.copy()
            dt = self._dt(sequence, time_s)
            s = self._state[0]
            growth = np.diag([(self.q * s) ** 2, (self.q * s * float(np.mean(z))) ** 2]) * dt
            prior_info = np.linalg.inv(self._cov + growth)
            self._cov = np.linalg.inv(prior_info + information)
            self._state = self._cov @ (prior_info @ self._state + A.T @ v * weight)
        if not float(self._state[0]) > 0:
            if float(fit.scale) > 0:  # a state the points cannot hold: start again from this frame
                self._state = np.array([float(fit.scale), float(fit.shift)])
                self._cov = np.linalg.inv(information)
            else:  # an inverted fit the past cannot right: hold the prediction
                self._state, self._cov = prior_state, prior_cov
        return float(self._state[0]), float(self._state[1])


@dataclass(frozen=True)
class WindowFrame:
    """What ``WindowGA`` reads of the current frame beside its points: the monocular (relative inverse depth)
    map, K, and the VIO's T_world_cam (training.sources.SourceFrame.vio_pose: NaN where the VIO had none)."""

    mono_inv: np.ndarray
    K: np.ndarray
    vio_pose: np.ndarray | None


class WindowGA:
    """``window:N`` (module docstring): keeps the last N - 1 frames' points, in their own camera frames, with
    the VIO's pose of each."""

    def __init__(self, frames: int = DEFAULTS["window"]) -> None:
        self.frames = TemporalGA("window", frames).value  # validates
        self.reset()

    def reset(self) -> None:
        self._sequence: str | None = None
        self._time: float | None = None
        self._past: list[tuple[np.ndarray, np.ndarray]] = []  # (VIO T_world_cam, points N x 3 in that camera)

    def state_dict(self) -> dict:
        raise InputError("--temporal-ga window runs along a sequence (eval, studies); infer takes filter or kalman")

    def load_state(self, state: dict, where: str) -> None:
        self.state_dict()

    def carried(self, frame: WindowFrame) -> tuple[np.ndarray, np.ndarray]:
        """The window's earlier points in the current frame: (monocular inverse depth where they land, their
        carried inverse depth)."""
        from visynth.training.warp import bilinear

        pose = frame.vio_pose
        if not self._past or not np.all(np.isfinite(pose)):
            return np.empty(0), np.empty(0)
        K = np.asarray(frame.K, np.float64)
        world_to_cam = np.linalg.inv(pose)
        zs, vs = [], []
        for past_pose, points in self._past:
            T = world_to_cam @ past_pose
            X = points @ T[:3, :3].T + T[:3, 3]
            X = X[X[:, 2] > 1e-6]
            u = K[0, 0] * X[:, 0] / X[:, 2] + K[0, 2]
            v = K[1, 1] * X[:, 1] / X[:, 2] + K[1, 2]
            mono, ok = bilinear(np.asarray(frame.mono_inv, np.float64), u, v)
            zs.append(mono[ok])
            vs.append(1.0 / X[ok, 2])
        return np.concatenate(zs), np.concatenate(vs)

    def update(
        self, sequence: str, time_s: float, fit: GlobalAlignment, z=None, v=None, pixels=None, frame=None
    ) -> GlobalAlignment:
        if z is None or v is None or pixels is None or frame is None:
            raise InputError("temporal GA window: needs the frame's points, pixels and WindowFrame")
        if frame.vio_pose is None:
            raise InputError(
                f"temporal GA window: {sequence} has no VIO trajectory; window carries points by the VIO's poses, so "
                "it needs a stored sparse set made by a VIO (vio/<name>/trajectory.tum beside sparse/<name>/, e.g. "
                "xivo_150_vio)"
            )
        if sequence != self._sequence:
            self.reset()
            self._sequence = sequence
        elif not float(time_s) > float(self._time):
            raise InputError(f"temporal GA: times of {sequence} must increase, got {self._time} then {time_s}")
        self._time = float(time_s)
        z = np.asarray(z, np.float64).ravel()
        v = np.asarray(v, np.float64).ravel()
        carried_z, carried_v = self.carried(frame)
        pose = np.asarray(frame.vio_pose, np.float64)
        if np.all(np.isfinite(pose)) and len(z) and self.frames > 1:
            # the current points, back-projected with their sparse depth, join the window for the next frames
            K = np.asarray(frame.K, np.float64)
            rows, cols = np.divmod(np.asarray(pixels), np.shape(frame.mono_inv)[1])
            depth = 1.0 / v
            points = np.stack([(cols - K[0, 2]) / K[0, 0] * depth, (rows - K[1, 2]) / K[1, 1] * depth, depth], 1)
            self._past = (self._past + [(pose, points)])[-(self.frames - 1) :]
        if int(fit.status) != AlignStatus.OK or not len(carried_z):
            return fit  # a degenerate frame stays degenerate (per-frame and temporal GA score the same frames)
        # a carried point the current frame's own fit disagrees with (a VIO pose off, an occluder in front of it
        # now) is left out: the gate is GATE_SIGMAS robust sd (MAD) of the frame's own residuals
        residual = v - (float(fit.scale) * z + float(fit.shift))
        sigma = max(1.4826 * float(np.median(np.abs(residual))), 1e-3 * float(np.mean(np.abs(v))))
        kept = np.abs(carried_v - (float(fit.scale) * carried_z + float(fit.shift))) <= GATE_SIGMAS * sigma
        pooled = fit_points(np.concatenate([z, carried_z[kept]]), np.concatenate([v, carried_v[kept]]))
        if int(pooled.status) != AlignStatus.OK or not float(pooled.scale) > 0:
            return fit
        return GlobalAlignment(
            scale=np.asarray(float(pooled.scale)),
            shift=np.asarray(float(pooled.shift)),
            n_points=np.asarray(fit.n_points),
            status=fit.status,
        )
