"""Sliding-window temporal GA (training.temporal.WindowGA, `--temporal-ga window[:N]`): earlier frames' sparse
points carried into the current frame by the VIO's relative poses, on analytic scenes; the VIO trajectory reader
(training.sources.vio_trajectory); and `visynth eval --temporal-ga window` recording its settings."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import H, K, W, pose

from visynth.base.errors import InputError
from visynth.training.align import fit_global_alignment, fit_points
from visynth.training.temporal import TemporalGA, WindowFrame, WindowGA


def plane_depth(T_world_cam, normal=(0.2, -0.1, 1.0), offset=4.0) -> np.ndarray:
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    d = rays @ T_world_cam[:3, :3].T
    n = np.asarray(normal, np.float64)
    return (offset - n @ T_world_cam[:3, 3]) / (d @ n)


def step(f, k, mono, sparse_inv, pixels, vio_pose, sequence="s"):
    """One frame through the filter as training.inputs.align_and_scaffold calls it."""
    flat = np.zeros(H * W, bool)
    flat[pixels] = True
    valid = flat.reshape(H, W)
    target = np.zeros(H * W)
    target[pixels] = sparse_inv
    fit = fit_global_alignment(mono, target.reshape(H, W), valid)
    z, v = mono[valid], target.reshape(H, W)[valid]
    order = np.flatnonzero(valid)
    return fit, f.update(sequence, 0.1 * k, fit, z, v, pixels=order, frame=WindowFrame(mono, K, vio_pose))


def test_a_static_camera_pools_the_windows_points_on_the_current_map():
    # Static scene, one exact pose: every earlier point lands on its own pixel at its own depth, so the window's
    # fit is the least squares over the window's points read on the *current* monocular map.
    rng = np.random.default_rng(0)
    depth = plane_depth(pose())
    f = WindowGA(3)
    history = []
    # inside the border: a point carried back onto the last column may round just outside the image
    interior = np.flatnonzero(np.pad(np.ones((H - 2, W - 2), bool), 1))
    for k in range(6):
        # each frame's own monocular noise and its own points' noise, bounded so that none falls outside the gate
        mono = (1.0 / depth) * 0.7 + 0.02 + rng.uniform(-0.005, 0.005, (H, W))
        pixels = np.sort(rng.choice(interior, 200, replace=False))
        sparse = 1.0 / depth.reshape(-1)[pixels] + rng.uniform(-0.007, 0.007, 200)
        own, out = step(f, k, mono, sparse, pixels, pose())
        history.append((pixels, sparse))
        window = history[-3:]
        z = np.concatenate([mono.reshape(-1)[p] for p, _ in window])
        v = np.concatenate([s for _, s in window])
        expected = fit_points(z, v)
        assert float(out.scale) == pytest.approx(float(expected.scale), rel=1e-9)
        assert float(out.shift) == pytest.approx(float(expected.shift), rel=1e-9, abs=1e-12)
        if k == 0:  # nothing to carry yet: the frame's own fit
            assert float(out.scale) == float(own.scale)


def test_points_carried_by_exact_poses_land_on_the_same_surface():
    # A moving camera over a tilted wall, exact sparse depth and a monocular map affine in the true inverse
    # depth: every carried point must satisfy the current frame's affine relation exactly.
    s0, t0 = 1.7, 0.03
    poses = [pose((0.5 * k, 2.0 * k, 0.0), (0.1 * k, -0.02 * k, 0.15 * k)) for k in range(4)]
    rng = np.random.default_rng(1)
    f = WindowGA(4)
    for k, p in enumerate(poses):
        depth = plane_depth(p)
        mono = (1.0 / depth - t0) / s0
        pixels = np.sort(rng.choice(H * W, 25, replace=False))
        _, out = step(f, k, mono, 1.0 / depth.reshape(-1)[pixels], pixels, p)
        assert float(out.scale) == pytest.approx(s0, rel=1e-6)
    z, v = f.carried(WindowFrame(mono, K, poses[-1]))
    assert len(z) > 40  # most of three earlier frames' 75 points are still in view
    np.testing.assert_allclose(v, s0 * z + t0, rtol=1e-6)
    # the same points under a wrong pose (a VIO 50 cm off) no longer agree with the map
    z, v = f.carried(WindowFrame(mono, K, poses[-1] @ pose(translation=(0.0, 0.0, 0.5))))
    assert np.max(np.abs(v - (s0 * z + t0)) / v) > 0.01


def test_points_a_wrong_vio_pose_carried_are_gated_out():
    # frame 0's VIO pose is 1 m off: its points land where the current map disagrees, so frame 1 keeps its own fit
    rng = np.random.default_rng(3)
    f = WindowGA(3)
    for k, (truth, vio) in enumerate([(pose(), pose(translation=(0.0, 0.0, 1.0))), (pose(), pose())]):
        depth = plane_depth(truth)
        mono = (1.0 / depth) * 0.7 + 0.02 + rng.uniform(-0.005, 0.005, (H, W))
        pixels = np.sort(rng.choice(H * W, 30, replace=False))
        own, out = step(f, k, mono, 1.0 / depth.reshape(-1)[pixels], pixels, vio)
    assert len(f.carried(WindowFrame(mono, K, pose()))[0]) > 20  # carried, then left out by the gate
    assert float(out.scale) == pytest.approx(float(own.scale), rel=1e-12)


def test_the_window_is_causal_and_forgets_what_left_it():
    rng = np.random.default_rng(2)
    depth = plane_depth(pose())
    frames = []
    for _ in range(8):
        mono = (1.0 / depth) * 0.5 + rng.normal(0, 0.02, (H, W))
        pixels = np.sort(rng.choice(H * W, 20, replace=False))
        frames.append((mono, (1.0 / depth.reshape(-1)[pixels]) * np.exp(rng.normal(0, 0.1, 20)), pixels))

    def run(frames, n=3):
        f = WindowGA(n)
        return [float(step(f, k, m, s, p, pose())[1].scale) for k, (m, s, p) in enumerate(frames)]

    full = run(frames)
    # the future changes nothing before it
    changed_future = frames[:5] + [(m * 3.0, s * 0.2, p) for m, s, p in frames[5:]]
    np.testing.assert_array_equal(run(changed_future)[:5], full[:5])
    # frame 1 leaves a 3-frame window at frame 4: changing it changes frames 1..3 only
    changed_past = list(frames)
    changed_past[1] = (frames[1][0], frames[1][1] * 2.0, frames[1][2])
    out = run(changed_past)
    assert out[0] == full[0] and all(out[k] != full[k] for k in (1, 2, 3))
    np.testing.assert_array_equal(out[4:], full[4:])


def test_a_degenerate_frame_stays_degenerate_and_a_missing_vio_pose_carries_nothing():
    depth = plane_depth(pose())
    mono = 1.0 / depth
    f = WindowGA(5)
    pixels = np.arange(0, H * W, 97)
    step(f, 0, mono, 1.0 / depth.reshape(-1)[pixels], pixels, pose())
    own, out = step(f, 1, mono, 1.0 / depth.reshape(-1)[:2], np.arange(2), pose())  # 2 points: too few
    assert int(out.status) == int(own.status) != 0
    nan = np.full((4, 4), np.nan)
    own, out = step(f, 2, mono * 2.0, 1.0 / depth.reshape(-1)[pixels], pixels, nan)
    assert float(out.scale) == float(own.scale)  # nothing carried into a frame the VIO lost
    with pytest.raises(InputError, match="no VIO trajectory"):
        step(WindowGA(3), 0, mono, 1.0 / depth.reshape(-1)[pixels], pixels, None)


def test_window_grammar_and_record():
    ga = TemporalGA.parse("window")
    assert ga.text == "window:10" and ga.needs_frame
    assert TemporalGA.parse("window:4").to_dict() == {
        "mode": "window",
        "text": "window:4",
        "frames": 4,
        "causal": True,
        "poses": "vio",
    }
    for bad in ("window:1", "window:2.5", "window:x", "window:inf"):
        with pytest.raises(InputError, match="window"):
            TemporalGA.parse(bad)
    with pytest.raises(InputError, match="infer"):
        WindowGA(3).state_dict()


def test_vio_trajectory_matches_frame_times(tmp_path):
    from types import SimpleNamespace

    from visynth.sim.formats.tum import write_tum
    from visynth.training.sources import vio_trajectory

    times = np.arange(6) / 30.0
    poses = np.stack([pose((0, 3.0 * k, 0), (0.01 * k, 0, 0)) for k in range(6)])
    folder = tmp_path / "vio" / "xivo_150_vio"
    folder.mkdir(parents=True)
    write_tum(folder / "trajectory.tum", times[[0, 1, 2, 4, 5]], poses[[0, 1, 2, 4, 5]])  # frame 3 untracked
    seq = SimpleNamespace(root=tmp_path, times=times)
    out = vio_trajectory(seq, "xivo_150_vio")
    np.testing.assert_allclose(out[[0, 1, 2, 4, 5]], poses[[0, 1, 2, 4, 5]], atol=1e-12)
    assert np.all(np.isnan(out[3]))
    assert vio_trajectory(seq, "vins_150_gt") is None and vio_trajectory(seq, None) is None


@pytest.mark.slow  # renders a sequence and runs eval
def test_eval_with_a_window_records_it(tmp_path, capsys):
    from tests.helpers import generated, run_in_process
    from visynth.sim.formats.tum import write_tum
    from visynth.sim.sequence.reader import load_sequence

    seq = generated(tmp_path / "seq", frames=4, width=64, height=48, sparse=("uniform:50:gt",))
    loaded = load_sequence(seq)
    # a VIO trajectory beside the stored set (here the ground truth moved 1 cm: the window reads this file)
    write_tum(
        seq / "vio" / "uniform_50_gt" / "trajectory.tum", loaded.times, loaded.poses @ pose(translation=(0.01, 0, 0))
    )
    out = tmp_path / "eval"
    args = ["eval", "--checkpoint", "none", "--dataset", f"visynth:{seq}", "--temporal", "--out", out]
    done = run_in_process(capsys, *args, "--temporal-ga", "window:3")
    assert done.returncode == 0, done.stderr
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["temporal_ga"] == TemporalGA.parse("window:3").to_dict()
    assert any("carried by the VIO's poses" in note for note in results["notes"])
    from visynth.training.infer import _online_ga

    with pytest.raises(InputError, match="visynth eval"):  # infer runs one image a call: no window
        _online_ga("window:3", tmp_path / "state.json", None, seq / "image_left" / "000000.png")
