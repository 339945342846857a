"""``vio/<name>/report.json`` and ``report.png``: how good the VIO run was, against the ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from visynth.sim.sparse.stats import ERROR_BINS_M
from visynth.vio.metrics import ate_rmse, path_length, rpe, umeyama

# The report's bins live here, beside the code that bins (vio.source only hands the rows over).
DEPTH_BINS_M = ERROR_BINS_M  # the sparse statistics' depth bins, so the report and stats.json bin alike
AGE_BINS = (1, 5, 10, 20, 50, np.iinfo(np.int64).max)


def _bins(values: np.ndarray, rel: np.ndarray, err: np.ndarray, edges) -> list[dict]:
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (values >= lo) & (values < hi)
        if not np.any(m):
            continue
        out.append(
            {
                "from": float(lo),
                "to": None if not np.isfinite(hi) or hi > 1e15 else float(hi),
                "points": int(m.sum()),
                "abs_rel_mean": float(np.mean(rel[m])),
                "abs_rel_median": float(np.median(rel[m])),
                "abs_error_median_m": float(np.median(err[m])),
            }
        )
    return out


def build_report(src) -> dict:
    inputs, p, c = src.inputs, src.params, src.vio.counters
    done = np.all(np.isfinite(src.poses.reshape(len(src.poses), -1)), axis=1)
    report: dict = {
        "init": p.init,
        "init_note": (
            "started from the ground-truth state at the first frame (pose, velocity; biases zero)"
            if p.init == "gt"
            else "started from nothing: a visual SfM over the first frames aligned to the preintegrated IMU "
            "for scale, gravity and velocity"
        ),
        "init_frame": src.init_frame,
        "frames": int(len(src.poses)),
        "frames_estimated": int(done.sum()),
        "keyframes": int(src.keyframe.sum()),
        "imu": {
            "preset_file": str(inputs.root / "imu" / "imu0.yaml"),
            "rate_hz": float((len(inputs.imu.t) - 1) / (inputs.imu.t[-1] - inputs.imu.t[0])),
        },
        "counts": {k: v for k, v in vars(c).items() if k != "events"},
        "sparse_points_from": dict(src.points_from),
        "events": c.events,
        "params": {k: getattr(p, k) for k in p.__dataclass_fields__},
    }
    ini = getattr(src, "_initialiser", None)
    if ini is not None:  # --init visual-inertial: how it went
        report["visual_inertial_init"] = {
            "attempts": ini.attempts,
            "succeeded": src.init_frame is not None,
            "last_failure": ini.last_failure or None,
            "gyro_bias_estimate": getattr(ini, "gyro_bias", np.full(3, np.nan)).tolist(),
            "sfm_scale_m_per_unit": getattr(ini, "scale", None),
        }
    lm = src.landmarks_per_frame[done]
    report["landmarks_per_frame"] = {
        "mean": float(lm.mean()) if len(lm) else 0.0,
        "min": int(lm.min()) if len(lm) else 0,
        "max": int(lm.max()) if len(lm) else 0,
    }
    ms = src.seconds * 1e3
    report["time_per_frame_ms"] = {
        "mean": float(ms.mean()),
        "median": float(np.median(ms)),
        "p95": float(np.percentile(ms, 95)),
        "max": float(ms.max()),
        "frames_per_second": float(1e3 / ms.mean()) if ms.mean() > 0 else None,
        "note": "the VIO back end only (the tracker runs before it; see bench/vio.py)",
    }
    truth = inputs.truth
    if truth is not None and done.sum() >= 3:
        est, gt, times = src.poses[done], truth.poses[done], inputs.times[done]
        ate_se3, _ = ate_rmse(est, gt, with_scale=False)
        ate_sim3, sim3 = ate_rmse(est, gt, with_scale=True)
        length = path_length(gt)
        report["trajectory"] = {
            "path_length_m": length,
            "duration_s": float(times[-1] - times[0]),
            "ate_se3_rmse_m": ate_se3,
            "ate_sim3_rmse_m": ate_sim3,
            "ate_se3_percent_of_path": 100.0 * ate_se3 / length if length > 0 else None,
            "scale_error_percent": 100.0 * (1.0 / sim3.scale - 1.0) if sim3.scale > 0 else None,
            "scale_note": "estimated / true length - 1, from the Sim(3) alignment",
            "rpe_1m": rpe(est, gt, times, 1.0, "m"),
            "rpe_1s": rpe(est, gt, times, 1.0, "s"),
        }
        if src.bias_rows:
            frames = np.array([f for f, _, _ in src.bias_rows])
            ba = np.array([a for _, a, _ in src.bias_rows])
            bg = np.array([g for _, _, g in src.bias_rows])
            true = [truth.at(inputs.imu_time(int(f))) for f in frames]
            ta = np.array([t[2] for t in true])
            tg = np.array([t[3] for t in true])
            report["bias"] = {
                "accel_final_estimated": ba[-1].tolist(),
                "accel_final_true": ta[-1].tolist(),
                "gyro_final_estimated": bg[-1].tolist(),
                "gyro_final_true": tg[-1].tolist(),
                "accel_error_rmse_m_s2": float(np.sqrt(np.mean(np.sum((ba - ta) ** 2, axis=1)))),
                "gyro_error_rmse_rad_s": float(np.sqrt(np.mean(np.sum((bg - tg) ** 2, axis=1)))),
            }
    if src.depth_rows:
        rows = np.concatenate(src.depth_rows)
        ok = rows[:, 1] > 0
        est_d, true_d, age = rows[ok, 0], rows[ok, 1], rows[ok, 2]
        err = np.abs(est_d - true_d)
        rel = err / true_d
        report["sparse_depth"] = {
            "points": int(ok.sum()),
            "against": "the rendered depth at the pixel each point is written to",
            "abs_rel_mean": float(rel.mean()),
            "abs_rel_median": float(np.median(rel)),
            "abs_error_median_m": float(np.median(err)),
            "by_depth_m": _bins(true_d, rel, err, DEPTH_BINS_M),
            "by_track_age": _bins(age, rel, err, AGE_BINS),
        }
    return report


def plot_report(src, report: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    done = np.all(np.isfinite(src.poses.reshape(len(src.poses), -1)), axis=1)
    truth = src.inputs.truth
    if truth is not None and done.sum() >= 3:
        est, gt = src.poses[done], truth.poses[done]
        a = umeyama(est[:, :3, 3], gt[:, :3, 3], with_scale=False)
        aligned = a.apply(est)[:, :3, 3]
        ax[0, 0].plot(gt[:, 0, 3], gt[:, 1, 3], "k-", label="ground truth")
        ax[0, 0].plot(aligned[:, 0], aligned[:, 1], "r-", label="VIO (SE(3)-aligned)")
        ax[0, 0].set_aspect("equal", adjustable="datalim")
        ax[0, 0].legend()
        tr = report.get("trajectory", {})
        ax[0, 0].set_title(
            f"top view: ATE {1e3 * tr.get('ate_se3_rmse_m', np.nan):.1f} mm "
            f"over {tr.get('path_length_m', np.nan):.1f} m"
        )
        err = np.linalg.norm(aligned - gt[:, :3, 3], axis=1)
        ax[0, 1].plot(src.inputs.times[done], 1e3 * err, "r-")
        ax[0, 1].set_xlabel("time (s)")
        ax[0, 1].set_ylabel("position error (mm)")
        ax[0, 1].set_title("position error after SE(3) alignment")
    ax[1, 0].plot(src.inputs.times, src.landmarks_per_frame, "b-")
    kf = src.keyframe
    ax[1, 0].plot(src.inputs.times[kf], src.landmarks_per_frame[kf], "b.", ms=3)
    ax[1, 0].set_xlabel("time (s)")
    ax[1, 0].set_ylabel("landmarks in the window")
    c = report["counts"]
    ax[1, 0].set_title(
        f"outliers {c['outliers_gate'] + c['outliers_after_solve']}, re-inits {c['reinitialisations']}, "
        f"lost {c['tracking_lost']}"
    )
    sd = report.get("sparse_depth")
    if sd:
        bins = sd["by_depth_m"]
        x = np.arange(len(bins))
        ax[1, 1].bar(x, [1e3 * b["abs_error_median_m"] for b in bins], color="tab:orange")
        for xi, b in zip(x, bins):
            ax[1, 1].annotate(
                f"{100 * b['abs_rel_median']:.2f} %\nn={b['points']}",
                (xi, 1e3 * b["abs_error_median_m"]),
                ha="center",
                va="bottom",
                fontsize=8,
            )
        ax[1, 1].set_xticks(x, [f"{b['from']:g}-{b['to']:g}" if b["to"] else f">{b['from']:g}" for b in bins])
        ax[1, 1].set_xlabel("true depth (m)")
        ax[1, 1].set_ylabel("median |depth error| (mm); labels: relative")
        ax[1, 1].margins(y=0.25)
        ax[1, 1].set_title(f"sparse depth: {sd['points']} points, median {100 * sd['abs_rel_median']:.2f} %")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
