"""The TartanAir export read with TartanAir's own conventions (its tools' ``pos_quats2SE`` and ``ned2cam``,
written out here, not visynth's conversion): the NED pose of frame k and frame k+1 carry frame k's depth into
frame k+1, where it must match frame k+1's depth; the sky is TartanAir's large value; and visynth's TartanAir
reader takes the folder as it takes the real dataset."""

import json

import numpy as np
import pytest
from helpers import generated, run_cli
from scipy.spatial.transform import Rotation

from visynth.sim.export import export
from visynth.sim.formats.tartanair import SKY_DEPTH_M
from visynth.sim.sequence.reader import load_sequence
from visynth.training.datasets.tartanair import TartanAirDataset

# TartanAir's ned2cam: camera (x right, y down, z forward) from NED body (x forward, y right, z down)
NED2CAM = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def pos_quat_to_se3(row) -> np.ndarray:
    """TartanAir's pose row tx ty tz qx qy qz qw -> 4x4 body-to-world (NED)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(row[3:]).as_matrix()
    T[:3, 3] = row[:3]
    return T


def relative_cam_motion(row_k, row_k1, ned2cam=NED2CAM) -> np.ndarray:
    """Frame k camera coordinates -> frame k+1 camera coordinates, TartanAir's way:
    ned2cam . T_{k+1}^-1 . T_k . ned2cam^-1."""
    return ned2cam @ np.linalg.inv(pos_quat_to_se3(row_k1)) @ pos_quat_to_se3(row_k) @ np.linalg.inv(ned2cam)


def bilinear(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    a, b = u - u0, v - v0
    return (
        image[v0, u0] * (1 - a) * (1 - b)
        + image[v0, u0 + 1] * a * (1 - b)
        + image[v0 + 1, u0] * (1 - a) * b
        + image[v0 + 1, u0 + 1] * a * b
    )


@pytest.fixture(scope="module")
def seq_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("tartan") / "street"
    # the primitive street: planar surfaces (on which bilinear inverse depth is exact) and sky seen from the drone
    return generated(d, preset="outdoor-basic", trajectory="drone", frames=4, fps=10.0, width=64, height=48, seed=5)


def test_tartanair_export_reprojects_frame_to_frame(seq_dir, tmp_path):
    traj = export(seq_dir, "tartanair", tmp_path / "ta")
    assert traj == tmp_path / "ta" / "street" / "Easy" / "P000"
    seq = load_sequence(seq_dir)
    note = json.loads((traj / "visynth_tartanair.json").read_text())
    K = np.array(note["K"])
    rows = np.loadtxt(traj / "pose_left.txt")
    assert rows.shape == (len(seq), 7)
    names = sorted(p.name for p in (traj / "depth_left").iterdir())
    assert names == [f"{i:06d}_left_depth.npy" for i in range(len(seq))]
    assert sorted(p.name for p in (traj / "image_left").iterdir()) == [f"{i:06d}_left.png" for i in range(len(seq))]
    errors, wrong = [], []
    for k in range(len(seq) - 1):
        d_k = np.load(traj / "depth_left" / f"{k:06d}_left_depth.npy")
        d_k1 = np.load(traj / "depth_left" / f"{k + 1:06d}_left_depth.npy")
        assert d_k.dtype == np.float32 and d_k.shape == (48, 64)
        truth = seq[k].depth
        sky = truth == 0
        assert sky.any() and np.all(d_k[sky] == SKY_DEPTH_M) and np.array_equal(d_k[~sky], truth[~sky])
        v, u = np.nonzero(~sky)
        z = d_k[v, u].astype(np.float64)
        X = np.linalg.inv(K) @ np.stack([u * z, v * z, z])  # frame k's surface points, camera frame
        # the same poses read as if they were camera poses (no ned2cam): what a wrong convention would give
        Z = relative_cam_motion(rows[k], rows[k + 1], np.eye(4)) @ np.vstack([X, np.ones(len(z))])
        wrong.append(np.median(np.abs(Z[2] - z) / z))
        Y = relative_cam_motion(rows[k], rows[k + 1]) @ np.vstack([X, np.ones(len(z))])
        pu, pv = K[0, 0] * Y[0] / Y[2] + K[0, 2], K[1, 1] * Y[1] / Y[2] + K[1, 2]
        inside = (Y[2] > 0) & (pu >= 0) & (pu < 63) & (pv >= 0) & (pv < 47)
        pu, pv, zk1 = pu[inside], pv[inside], Y[2][inside]
        inv = 1.0 / d_k1.astype(np.float64)  # 1/z is affine across a plane: bilinear inverse depth is exact there
        corners = np.stack(
            [d_k1[np.floor(pv).astype(int) + dv, np.floor(pu).astype(int) + du] for dv in (0, 1) for du in (0, 1)]
        )
        solid = np.all(corners < SKY_DEPTH_M, axis=0)  # the sky never stands in for a surface
        predicted = 1.0 / bilinear(inv, pu[solid], pv[solid])
        errors.append(np.abs(predicted - zk1[solid]) / zk1[solid])
    rel = np.concatenate(errors)
    assert len(rel) > 1000 and np.median(rel) < 1e-5
    assert min(wrong) > 100 * np.median(rel)
    # visynth's TartanAir reader takes the export as it takes the real dataset (K from the note)

    data = TartanAirDataset(tmp_path / "ta", K=K)
    assert len(data) == len(seq) and data.sequences[0].name == "street/Easy/P000"
    sample = data[1]
    assert np.array_equal(sample.rgb, seq[1].rgb) and np.array_equal(sample.K, seq.K)
    assert np.array_equal(data.pose_ned(2), rows[2]) and np.allclose(note["times_s"], seq.times)


def test_tartanair_export_refuses_what_is_not_a_sequence(tmp_path):
    (tmp_path / "empty").mkdir()
    r = run_cli("export", tmp_path / "empty", "--format", "tartanair", "--out", tmp_path / "ta")
    assert r.returncode == 2 and "Traceback" not in r.stderr and r.stderr.count("\n") == 1, r.stderr
    assert not (tmp_path / "ta").exists()
