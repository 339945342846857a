"""The GTSAM fixed-lag VIO (vio/): exactness on ideal data, its outputs, bad input, failures, determinism."""

import functools
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import generated, run_cli, run_in_process

from visynth.base.errors import InputError
from visynth.sim.export import export
from visynth.sim.formats.tum import read_tum
from visynth.sim.frames import invert_pose, make_pose
from visynth.sim.generate import GenerateConfig
from visynth.sim.sequence.meta import read_meta, write_meta
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.depth import DepthContext
from visynth.sim.sparse.sparsify import SparsifySpec
from visynth.sim.sparse.spec import parse_spec
from visynth.sim.sparse.trackers import TruthTracker
from visynth.training.sources import frame_groups, with_sparse
from visynth.vio.metrics import ate_rmse, evo_path_pairs, rpe, umeyama
from visynth.vio.params import VioParams
from visynth.vio.source import VioDepth

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ideal(tmp_path_factory):
    """6 s of handheld motion at 160x120, 20 fps, ideal 400 Hz IMU, and a `vio:60` set made by generate."""
    d = tmp_path_factory.mktemp("vio") / "seq"
    generated(d, frames=120, fps=20.0, width=160, height=120, seed=3, imu="ideal", sparse=("vio:60",))
    return d


def run_truth(seq_dir, params: VioParams, frames=None, name=""):
    """The VIO on perfect associations; returns (source, per-frame [(depths, kept, true depths)])."""
    seq = load_sequence(seq_dir)
    src = VioDepth(DepthContext(seq.K, seq.poses, 0, seq, name), params)
    tracker = TruthTracker({"max_features": 60}, seq.K)
    out = []
    for i in range(len(seq) if frames is None else frames):
        f = seq[i]
        tracked = tracker.track_truth(f.depth, f.T_world_cam)
        d = src.depths(i, tracked, f.depth)
        T_cw = invert_pose(f.T_world_cam)
        true = np.array([T_cw[2, :3] @ tracker.world_points[t] + T_cw[2, 3] for t in tracked.ids.tolist()])
        out.append((d.depth, d.kept, true))
    return src, out


def test_exact_on_ideal_imu_and_perfect_tracks(ideal):
    src, frames = run_truth(ideal, VioParams())
    src.finish()
    r = src.report
    assert r["frames_estimated"] == 120 and r["counts"]["reinitialisations"] == 0
    # the bar is ATE < 1 mm and depth within 0.1 %; exact factors do far better, so the test is sharper
    assert r["trajectory"]["ate_se3_rmse_m"] < 1e-4, r["trajectory"]
    assert abs(r["trajectory"]["scale_error_percent"]) < 0.01
    rel = np.concatenate([np.abs(d[k] - t[k]) / t[k] for d, k, t in frames])
    assert len(rel) > 1000
    assert np.median(rel) < 1e-4 and np.percentile(rel, 99) < 1e-3, (np.median(rel), np.percentile(rel, 99))
    assert r["counts"]["outliers_gate"] + r["counts"]["outliers_after_solve"] == 0


def test_tracks_without_a_landmark_take_depth_from_the_vios_own_poses(ideal):
    """VOID's recipe: a track the VIO holds no landmark for is triangulated from the VIO's estimated poses; the
    VIO itself is untouched (the same landmark points), and on ideal data those depths are exact too."""
    off, frames_off = run_truth(ideal, VioParams(triangulate_tracks=False), frames=60)
    on, frames_on = run_truth(ideal, VioParams(), frames=60)
    assert off.points_from["triangulated"] == 0 and on.points_from["triangulated"] > 100
    assert on.points_from["landmark"] == off.points_from["landmark"]
    assert (
        sum(k.sum() for _, k, _ in frames_on) == sum(k.sum() for _, k, _ in frames_off) + on.points_from["triangulated"]
    )
    rel = np.concatenate([np.abs(d[k] - t[k]) / t[k] for d, k, t in frames_on])
    assert np.percentile(rel, 99) < 1e-3, np.percentile(rel, 99)


def test_the_vio_keeps_landmarks_of_the_longest_tracks_only_and_triangulates_the_rest(ideal):
    seq = load_sequence(ideal)
    src = VioDepth(DepthContext(seq.K, seq.poses, 0, seq, ""), VioParams(max_landmarks=20))
    tracker = TruthTracker({"max_features": 60}, seq.K)
    first, kept, created = set(), 0, set()
    for i in range(60):
        f = seq[i]
        tracked = tracker.track_truth(f.depth, f.T_world_cam)
        first |= set(tracked.ids[:20].tolist())
        kept += int(src.depths(i, tracked, f.depth).kept.sum())
        created |= set(src.landmarks)
    assert created and created <= first  # the VIO saw only each frame's first 20 tracks
    assert src.points_from["triangulated"] > src.points_from["landmark"] / 2
    assert kept == src.points_from["triangulated"] + src.points_from["landmark"]


def test_a_wrong_time_shift_breaks_exactness(ideal, tmp_path):
    """The same data with the IMU clock 20 ms off: the factors disagree, and the error shows it."""
    d = tmp_path / "shifted"
    shutil.copytree(ideal, d)
    meta = read_meta(d)
    meta["imu"]["timeshift_cam_imu"] = 0.02
    write_meta(d, meta)
    src, _ = run_truth(d, VioParams(), frames=60)
    src.finish()
    good, _ = run_truth(ideal, VioParams(), frames=60)
    good.finish()
    assert src.report["trajectory"]["ate_se3_rmse_m"] > 5 * good.report["trajectory"]["ate_se3_rmse_m"]


def test_visual_inertial_init_recovers_scale_and_gravity(ideal):
    src, _ = run_truth(ideal, VioParams(init="visual-inertial", init_min_points=20), frames=80)
    src.finish()
    r = src.report
    assert r["init_frame"] is not None and r["frames_estimated"] >= 50
    assert r["visual_inertial_init"]["succeeded"] and json.loads(json.dumps(r))  # the report is plain JSON
    assert abs(r["trajectory"]["scale_error_percent"]) < 1.0, r["trajectory"]
    assert r["trajectory"]["ate_sim3_rmse_m"] < 5e-3
    # its world is gravity-aligned: the estimated camera z axes tilt like the true ones
    done = np.all(np.isfinite(src.poses.reshape(len(src.poses), -1)), axis=1)
    est_up = src.poses[done][:, :3, :3].transpose(0, 2, 1)[:, :, 2]  # world z in camera axes
    true_up = src.inputs.truth.poses[done][:, :3, :3].transpose(0, 2, 1)[:, :, 2]
    assert np.degrees(np.max(np.arccos(np.clip(np.sum(est_up * true_up, axis=1), -1, 1)))) < 1.0


def test_generate_vio_set_and_outputs(ideal):
    seq = load_sequence(ideal)
    settings = json.loads((ideal / "sparse" / "vio_60" / "settings.json").read_text())
    assert settings["spec"]["pattern"] == "vins" and settings["spec"]["source"] == "vio"
    assert "VIO" in settings["provenance"] and seq.meta["sparse"]["vio_60"]["source"] == "vio"
    times, poses = read_tum(ideal / "vio" / "vio_60" / "trajectory.tum")
    assert np.allclose(times, seq.times)
    report = json.loads((ideal / "vio" / "vio_60" / "report.json").read_text())
    for key in ("trajectory", "bias", "landmarks_per_frame", "counts", "sparse_depth", "time_per_frame_ms"):
        assert key in report
    assert report["init"] == "gt" and "ground-truth" in report["init_note"]
    assert {"rpe_1m", "rpe_1s", "ate_sim3_rmse_m", "scale_error_percent"} <= set(report["trajectory"])
    assert (ideal / "vio" / "vio_60" / "report.png").stat().st_size > 10_000


def test_cli_truth_run_is_deterministic(ideal, tmp_path, capsys):
    d = tmp_path / "copy"
    shutil.copytree(ideal, d)
    real, here = functools.partial(run_cli, timeout=600), functools.partial(run_in_process, capsys)
    for name, run in (("a", real), ("b", here)):  # one run in a real process, the other in this one
        r = run("vio", d, "--tracker", "truth", "--points", "40", "--name", name, "--quiet")
        assert r.returncode == 0, r.stderr
        assert "ATE" in r.stdout
    assert (d / "vio" / "a" / "trajectory.tum").read_bytes() == (d / "vio" / "b" / "trajectory.tum").read_bytes()
    for folder in ("depth", "validity"):
        a = sorted((d / "sparse" / "a" / folder).glob("*.png"))
        assert len(a) == 120
        for p in a:
            assert p.read_bytes() == (d / "sparse" / "b" / folder / p.name).read_bytes()


def test_bad_input_ends_in_one_message(ideal, tmp_path, capsys):
    d = tmp_path / "noimu"
    shutil.copytree(ideal, d, ignore=shutil.ignore_patterns("sparse", "vio"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("lag_s: 2.0\nwindow: 3\n")
    r = run_cli("vio", d, "--params", bad, "--quiet", timeout=600)
    assert r.returncode == 2 and "unknown key" in r.stderr and "window" in r.stderr and "Traceback" not in r.stderr
    # an IMU slower than the frames
    lines = (d / "imu" / "imu0.csv").read_text().splitlines()
    (d / "imu" / "imu0.csv").write_text("\n".join([lines[0]] + lines[1::40]) + "\n")  # 10 Hz < 20 fps
    r = run_in_process(capsys, "vio", d, "--quiet")  # the first case ran in a real process; the rest in this one
    assert r.returncode == 2 and "slower than" in r.stderr and "Traceback" not in r.stderr
    # no IMU at all
    shutil.rmtree(d / "imu")
    meta = read_meta(d)
    del meta["imu"]
    write_meta(d, meta)
    r = run_in_process(capsys, "vio", d, "--quiet")
    assert r.returncode == 2 and "no IMU" in r.stderr and "Traceback" not in r.stderr
    assert not (d / "vio").exists() and not list(d.glob("sparse/*vio*"))  # nothing half-written


def test_frames_without_tracks_and_divergence_are_counted(ideal, tmp_path, capsys):
    import cv2

    d = tmp_path / "grey"
    shutil.copytree(ideal, d, ignore=shutil.ignore_patterns("sparse", "vio"))
    for i in (40, 41, 42):
        cv2.imwrite(str(d / "image_left" / f"{i:06d}_left.png"), np.full((120, 160, 3), 128, np.uint8))
    r = run_in_process(capsys, "vio", d, "--tracker", "vins", "--points", "60", "--quiet")  # (real: the CLI test)
    assert r.returncode == 0, r.stderr
    report = json.loads((d / "vio" / "vio_60" / "report.json").read_text())
    assert report["counts"]["frames_without_tracks"] == 3 and report["frames_estimated"] == 120
    # impossible bounds: every keyframe "diverges"; each is counted and the run still finishes
    src, _ = run_truth(ideal, VioParams(max_velocity_m_s=0.01), frames=30)
    c = src.vio.counters
    assert c.divergences > 3 and c.reinitialisations == c.divergences + c.failed_solves
    assert np.all(np.isfinite(src.poses[:30]))


def test_vio_spec_shorthand():
    assert parse_spec("vio:150") == ("vio_150", "vins", 150, "vio")
    with pytest.raises(InputError, match="--imu"):
        GenerateConfig(frames=10, sparse=("vio:150",))  # refused before anything renders
    assert parse_spec("vio:80:mine") == ("mine", "vins", 80, "vio")
    assert parse_spec("xivo:100:vio") == ("xivo_100_vio", "xivo", 100, "vio")


def test_alignment_and_rpe_on_known_motions():
    rng = np.random.default_rng(0)
    from scipy.spatial.transform import Rotation

    n = 50
    gt = make_pose(Rotation.random(n, random_state=1).as_matrix(), np.cumsum(rng.normal(0, 0.1, (n, 3)), axis=0))
    R = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix()
    s, t = 0.8, np.array([1.0, 2.0, 3.0])
    est = make_pose(R @ gt[:, :3, :3], s * gt[:, :3, 3] @ R.T + t)  # a similarity of the truth
    a = umeyama(est[:, :3, 3], gt[:, :3, 3], with_scale=True)
    assert np.isclose(a.scale, 1 / s) and np.allclose(a.R, R.T, atol=1e-9)
    assert ate_rmse(est, gt, with_scale=True)[0] < 1e-9
    assert ate_rmse(est, gt, with_scale=False)[0] > 0.01
    times = np.arange(n) * 0.1
    assert rpe(gt, gt, times, 1.0, "s")["translation_rmse_m"] < 1e-12
    moved = gt.copy()
    moved[25:, :3, 3] += [0.05, 0.0, 0.0]  # one 5 cm jump: RPE sees it, over pairs that straddle it
    assert 0.0 < rpe(moved, gt, times, 1.0, "s")["translation_rmse_m"] <= 0.05


def test_export_tum_writes_the_vio_beside_the_truth(ideal, tmp_path):
    path = export(ideal, "tum", tmp_path / "tum")
    t_gt, _ = read_tum(path)
    t_vio, poses = read_tum(tmp_path / "tum" / "vio_vio_60.tum")
    assert np.array_equal(t_gt, t_vio) and np.all(np.isfinite(poses))


def test_vio_is_a_source_of_the_sparsity_study(ideal):
    frames = list(with_sparse(frame_groups("visynth", ideal), SparsifySpec("truth", 40, "vio"), 0, 40))
    assert len(frames) == 40
    assert sum(int(f.sample.sparse_valid.sum()) for f in frames) > 300
    assert sorted(p.name for p in (ideal / "vio").iterdir()) == ["vio_60"]  # a study writes nothing into the dataset


def test_rpe_1m_is_evo_rpe_all_pairs():
    """The report's rpe_1m against evo's own metrics.RPE (delta 1 m, all pairs, evo_rpe's defaults): the same
    pairs and the same RMSE, on a noisy estimate of a curving path whose frames are ~4 cm apart."""
    from evo.core import metrics
    from evo.core.trajectory import PosePath3D
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(4)
    n = 200
    s = np.linspace(0, 8, n)
    gt = make_pose(
        Rotation.from_rotvec(np.outer(s, [0.0, 0.0, 0.3])).as_matrix(),
        np.stack([np.sin(s), np.cos(0.5 * s), 0.1 * s], axis=1),
    )
    est = gt.copy()
    est[:, :3, 3] += np.cumsum(rng.normal(0, 0.004, (n, 3)), axis=0)
    est[:, :3, :3] = Rotation.from_rotvec(rng.normal(0, 0.003, (n, 3))).as_matrix() @ est[:, :3, :3]
    ours = rpe(est, gt, np.arange(n) * 0.1, 1.0, "m")
    for relation, key, scale in (
        (metrics.PoseRelation.translation_part, "translation_rmse_m", 1.0),
        (metrics.PoseRelation.rotation_angle_deg, "rotation_rmse_deg", 1.0),
    ):
        m = metrics.RPE(relation, delta=1.0, delta_unit=metrics.Unit.meters, all_pairs=True)
        m.process_data((PosePath3D(poses_se3=list(gt)), PosePath3D(poses_se3=list(est))))
        assert ours["pairs"] == len(m.error) > 100
        assert ours[key] == pytest.approx(m.get_statistic(metrics.StatisticsType.rmse) * scale, rel=1e-9)
    # pairs follow the estimate's path, so a stretched estimate pairs nearer frames than the truth would

    i, j = evo_path_pairs(est, 1.0)
    m = metrics.RPE(metrics.PoseRelation.translation_part, 1.0, metrics.Unit.meters, all_pairs=True)
    m.process_data((PosePath3D(poses_se3=list(gt)), PosePath3D(poses_se3=list(est))))
    assert m.delta_ids == j.tolist()


def test_the_vio_source_triangulates_a_track_seen_twice_as_vins_mono_does():
    """VINS-Mono triangulates a feature once it has two observations: with the vio source's defaults a point
    seen from two camera centres 0.57 deg apart gets its exact depth at the second view; one seen once is young,
    one 0.19 deg apart waits for more parallax."""
    from visynth.vio.params import VioParams
    from visynth.vio.source import track_triangulator

    K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
    points = np.array([[0.0, 0.0, 2.0], [0.0, 0.1, 6.0], [0.2, -0.1, 3.0]])  # world = camera 0's frame
    centres = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0]])  # 0.02 m: 0.57 deg at 2 m, 0.19 deg at 6 m
    tri = track_triangulator(K, VioParams())
    for frame, centre in enumerate(centres):
        seen = [0, 1] if frame == 0 else [0, 1, 2]  # point 2 appears in the second frame only
        cam = points[seen] - centre
        pixels = (cam @ K.T)[:, :2] / cam[:, 2:]
        tri.observe(frame, np.array(seen), pixels, make_pose(np.eye(3), centre))
        if frame == 0:
            assert tri.point(0) == (None, "young")
    X, why = tri.point(0)
    assert why == "" and np.allclose(X, points[0], atol=1e-6)
    assert tri.point(1) == (None, "parallax")
    assert tri.point(2) == (None, "young")
