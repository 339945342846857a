"""`visynth view`: a small sequence written as a rerun recording headless, then read back with rerun's own
reader (rerun.chunk.RrdReader): every entity is there, with one row per frame, and its values are the
sequence's."""

import numpy as np
import pytest
from helpers import generated, run_cli, run_in_process

from visynth.imu_synth.formats import read_euroc_imu_csv
from visynth.sim.formats.tum import write_tum
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.store import read_sparse

FRAMES = 4


@pytest.fixture(scope="module")
def seq_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("view") / "room"
    generated(
        d, frames=FRAMES, fps=5.0, width=32, height=24, seed=1, imu="euroc", imu_rate=40.0, sparse=("uniform:10:gt",)
    )
    seq = load_sequence(d)
    moved = seq.poses.copy()
    moved[:, :3, 3] += 0.05  # a "VIO" 5 cm off the truth
    (d / "vio" / "run").mkdir(parents=True)
    write_tum(d / "vio" / "run" / "trajectory.tum", seq.times, moved)
    return d


def read_recording(path):
    import rerun.chunk

    rows: dict[str, list] = {}
    for chunk in rerun.chunk.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name not in ("rerun.controls.RowId", "log_time", "time"):
                rows.setdefault(chunk.entity_path, {}).setdefault(name, []).extend(batch.column(name).to_pylist())
    return rows


def test_view_writes_a_recording_rerun_reads_back(seq_dir, tmp_path, capsys):
    out = tmp_path / "room.rrd"
    r = run_in_process(capsys, "view", seq_dir, "--out", out)
    assert r.returncode == 0, r.stderr
    assert f"{FRAMES} frames, sparse sets uniform_10_gt, VIO runs run" in r.stdout
    seq = load_sequence(seq_dir)
    rec = read_recording(out)
    image, sparse = "/world/camera/image", "/world/camera/image/sparse/uniform_10_gt"
    assert {
        "/world",
        "/world/camera",
        image,
        f"{image}/depth",
        f"{image}/instances",
        sparse,
        "/world/trajectory/ground_truth",
        "/world/trajectory/vio/run",
        "/imu/gyro",
        "/imu/accel",
    } <= set(rec)
    assert sorted(rec[image]["frame"]) == list(range(FRAMES)) and len(rec[image]["Image:buffer"]) == FRAMES
    assert len(rec[f"{image}/depth"]["DepthImage:buffer"]) == FRAMES
    k = 2
    order = rec[f"{image}/depth"]["frame"].index(k)
    depth = np.frombuffer(bytes(rec[f"{image}/depth"]["DepthImage:buffer"][order][0]), np.float32).reshape(24, 32)
    assert np.array_equal(depth, seq[k].depth)
    rgb = np.frombuffer(bytes(rec[image]["Image:buffer"][rec[image]["frame"].index(k)][0]), np.uint8)
    assert np.array_equal(rgb.reshape(24, 32, 3), seq[k].rgb)
    # the pinhole is the sequence's K (rerun stores it column-major)
    (K,) = rec[image]["Pinhole:image_from_camera"]
    assert np.allclose(np.array(K[0]).reshape(3, 3).T, seq.K)
    # the camera's pose at frame k
    cam = rec["/world/camera"]
    t = cam["Transform3D:translation"][cam["frame"].index(k)][0]
    assert np.allclose(t, seq.poses[k][:3, 3])
    # sparse points: the valid pixels (rerun's pixel centres are at +0.5), coloured, and the set's recipe
    points = [p for p, f in zip(rec[sparse]["Points2D:positions"], rec[sparse].get("frame", [])) if f == k]
    valid = read_sparse(seq_dir, "uniform_10_gt", k)[1]
    v, u = np.nonzero(valid)
    assert np.allclose(sorted(map(tuple, points[0])), sorted(zip(u + 0.5, v + 0.5)))
    recipe = {k: v for k, v in rec[sparse].items() if "pattern" in k or "source" in k}
    assert len(recipe) == 2 and "uniform" in str(recipe) and "gt" in str(recipe), sorted(rec[sparse])
    # the trajectories: every camera centre, and the VIO's 5 cm off
    (gt,) = rec["/world/trajectory/ground_truth"]["LineStrips3D:strips"]
    (vio,) = rec["/world/trajectory/vio/run"]["LineStrips3D:strips"]
    assert np.allclose(gt[0], seq.poses[:, :3, 3]) and np.allclose(np.array(vio[0]) - gt[0], 0.05)
    # the IMU: every sample, 3 series

    imu = read_euroc_imu_csv(seq_dir / "imu" / "imu0.csv")
    gyro = np.array(rec["/imu/gyro"]["Scalars:scalars"])
    assert gyro.shape == (len(imu.timestamps_ns), 3) and np.allclose(gyro, imu.gyro)


def test_view_every_nth_frame_and_bad_input(seq_dir, tmp_path, capsys):
    out = tmp_path / "every.rrd"
    assert run_in_process(capsys, "view", seq_dir, "--out", out, "--every", "2").returncode == 0
    rec = read_recording(out)
    assert sorted(rec["/world/camera/image"]["frame"]) == [0, 2] and len(rec["/world/camera"]["frame"]) == FRAMES
    for args, words in (
        (["view", seq_dir], "--out FILE.rrd or --spawn"),
        (["view", seq_dir, "--out", tmp_path / "x.txt"], "ending in .rrd"),
        (["view", seq_dir, "--out", tmp_path / "x.rrd", "--every", "0"], "--every"),
        (["view", tmp_path, "--out", tmp_path / "x.rrd"], str(tmp_path)),
    ):
        r = run_in_process(capsys, *args)
        assert r.returncode == 2 and words in r.stderr and r.stderr.count("\n") == 1, (args, r.stderr)
    assert not (tmp_path / "x.rrd").exists()
    r = run_cli("view", tmp_path / "nothing", "--out", tmp_path / "x.rrd")
    assert r.returncode == 2 and "Traceback" not in r.stderr
