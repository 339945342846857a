"""Allan deviation of IMU data and the Kalibr noise values read from it.

Overlapping Allan deviation from ``allantools.oadev`` (rate samples, ``data_type="freq"``). The Kalibr
values are read as docs/design.md §5 says: the white-noise density N is the −1/2-slope line ``N/√τ`` read at
τ = 1 s, the random walk K is the +1/2-slope line ``K·√(τ/3)`` read at τ = 3 s.

Where the lines sit is fitted, not read off a single tangent point: Kalibr's model (white noise plus a
bias random walk) has the Allan variance ``σ²(τ) = N²/τ + K²τ/3``, linear in (N², K²) >= 0. It is fitted
by non-negative least squares on errors relative to the model (iteratively reweighted), each τ weighted
by its number of independent windows (T/τ), so the long-τ points, whose estimates scatter most, count
least; near the crossover both lines inform the fit. ``with_floor=True`` adds a flat term B² (a bias-instability
floor, which real sensors have and Kalibr's model lacks) so that it does not leak into N or K;
``bias_instability`` reports it with the usual flicker reading ``floor / 0.664``.

A random walk is only seen on averaging times past the crossover τc = √3·N/K, so K needs records many
times τc long (τc is about 6 minutes for the d435i gyro preset): the white-noise density converges fast,
the random walk slowly.
"""

from __future__ import annotations

from dataclasses import dataclass

import allantools
import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from scipy.optimize import nnls

from visynth.base.io import atomic_path
from visynth.imu_synth.errors import ImuInputError

FLICKER_FLOOR = 0.664  # Allan-deviation floor of flicker noise / bias instability coefficient


@dataclass(frozen=True)
class AllanCurve:
    taus: np.ndarray  # (M,) s
    adev: np.ndarray  # (M, axes)
    n_samples: int
    rate_hz: float


@dataclass(frozen=True)
class AllanFit:
    """Per-axis Kalibr values (arrays of length ``axes``)."""

    noise_density: np.ndarray  # N: the -1/2 line at tau = 1 s (units/√Hz)
    random_walk: np.ndarray  # K: the +1/2 line at tau = 3 s (units·√Hz)
    bias_instability: np.ndarray  # flat floor / 0.664

    def model_adev(self, taus: np.ndarray) -> np.ndarray:
        """(M, axes) fitted Allan deviation."""
        taus = np.asarray(taus, dtype=float)[:, None]
        floor = (FLICKER_FLOOR * self.bias_instability) ** 2
        return np.sqrt(self.noise_density**2 / taus + floor + self.random_walk**2 * taus / 3.0)


def default_taus(n_samples: int, rate_hz: float, per_decade: int = 20) -> np.ndarray:
    """Log-spaced averaging times from one sample to a quarter of the record, one per integer window."""
    max_m = max(1, n_samples // 4)
    windows = np.unique(np.round(np.logspace(0, np.log10(max_m), per_decade * max(1, int(np.log10(max_m)) + 1))))
    return windows.astype(np.int64) / rate_hz


def allan_deviation(samples: np.ndarray, rate_hz: float, taus: np.ndarray | None = None) -> AllanCurve:
    """Overlapping Allan deviation of each column of ``samples`` (N,) or (N, axes) taken at ``rate_hz``."""
    data = np.asarray(samples, dtype=float)
    if data.ndim == 1:
        data = data[:, None]
    n = data.shape[0]
    if n < 16:
        raise ImuInputError(f"Allan deviation needs at least 16 samples, got {n}")
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ImuInputError(f"Allan deviation needs a positive sample rate, got {rate_hz!r}")
    taus = default_taus(n, rate_hz) if taus is None else np.asarray(taus, dtype=float)
    curves = []
    out_taus = None
    for column in data.T:
        tau_out, adev, _, _ = allantools.oadev(column, rate=rate_hz, data_type="freq", taus=taus)
        if out_taus is None:
            out_taus = np.asarray(tau_out)
        curves.append(np.asarray(adev))
    return AllanCurve(out_taus, np.stack(curves, axis=1), n, float(rate_hz))


def fit_allan(curve: AllanCurve, with_floor: bool = False) -> AllanFit:
    """Fit N, K (and the floor B with ``with_floor``) per axis (module doc)."""
    taus = curve.taus
    duration = curve.n_samples / curve.rate_hz
    weights = np.sqrt(np.maximum(duration / taus, 1.0))  # sqrt: they multiply residuals, not squares
    terms = [1.0 / taus, taus / 3.0] + ([np.ones_like(taus)] if with_floor else [])
    design = np.stack(terms, axis=1)
    noise, walk, floor = [], [], []
    for axis in range(curve.adev.shape[1]):
        variance = curve.adev[:, axis] ** 2
        ok = np.isfinite(variance) & (variance > 0)
        if not ok.any() and np.all(variance == 0):  # a noise-free signal
            noise.append(0.0), walk.append(0.0), floor.append(0.0)
            continue
        if ok.sum() < design.shape[1] + 1:
            raise ImuInputError("Allan fit needs more averaging times with a positive deviation (record too short?)")
        coefficients = _fit_relative(design[ok], variance[ok], weights[ok])
        noise.append(np.sqrt(coefficients[0]))
        walk.append(np.sqrt(coefficients[1]))
        floor.append(np.sqrt(coefficients[2]) / FLICKER_FLOOR if with_floor else 0.0)
    return AllanFit(np.array(noise), np.array(walk), np.array(floor))


def _fit_relative(design: np.ndarray, variance: np.ndarray, weights: np.ndarray, iterations: int = 8) -> np.ndarray:
    """Non-negative coefficients minimising Σ w (model − s)² / model² by reweighting.

    Residuals relative to the model, not to the data: a long-τ estimate that happens to fall far below
    the truth (few windows, a chi-square with few degrees of freedom) must not dominate the fit.
    """
    reference = variance
    for _ in range(iterations):
        scale = weights / reference
        coefficients, _ = nnls(design * scale[:, None], variance * scale)
        model = design @ coefficients
        if not np.all(model > 0):
            break
        reference = model
    return coefficients


def plot_allan(curves: dict[str, tuple[AllanCurve, AllanFit]], path, title: str = "") -> None:
    """One log-log panel per sensor: measured deviation per axis, fitted −1/2 and +1/2 lines, N and K marks."""
    matplotlib.use("Agg")
    units = {"gyro": ("rad/s", "rad/s/√Hz", "rad/s²/√Hz"), "accel": ("m/s²", "m/s²/√Hz", "m/s³/√Hz")}
    fig, axes = plt.subplots(1, len(curves), figsize=(6.5 * len(curves), 5), squeeze=False)
    for ax, (name, (curve, fit)) in zip(axes[0], curves.items()):
        unit, n_unit, k_unit = units.get(name, ("", "", ""))
        for axis, colour in zip(range(curve.adev.shape[1]), ("tab:red", "tab:green", "tab:blue")):
            label = "xyz"[axis] if curve.adev.shape[1] == 3 else str(axis)
            ax.loglog(curve.taus, curve.adev[:, axis], color=colour, lw=1.2, label=f"{label}")
            n, k = fit.noise_density[axis], fit.random_walk[axis]
            ax.loglog(curve.taus, n / np.sqrt(curve.taus), color=colour, ls="--", lw=0.8)
            if k > 0:
                ax.loglog(curve.taus, k * np.sqrt(curve.taus / 3.0), color=colour, ls=":", lw=0.8)
            ax.plot([1.0], [n], "o", color=colour, ms=5)
            if k > 0:
                ax.plot([3.0], [k], "s", color=colour, ms=5)
        positive = curve.adev[curve.adev > 0]
        if positive.size:
            ax.set_ylim(positive.min() / 3.0, positive.max() * 2.0)  # fitted lines must not squash the data
        mean_n, mean_k = fit.noise_density.mean(), fit.random_walk.mean()
        ax.set_title(f"{name}: N = {mean_n:.3e} {n_unit}, K = {mean_k:.3e} {k_unit} (axis mean)", fontsize=9)
        ax.set_xlabel("τ [s]")
        ax.set_ylabel(f"Allan deviation [{unit}]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(title="axis (dashed −½: N at τ=1 s ●, dotted +½: K at τ=3 s ■)", fontsize=8, title_fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
