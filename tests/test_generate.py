import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh
from helpers import run_cli, run_in_process
from scipy.spatial.transform import Rotation

from visynth.base.errors import InputError
from visynth.sim.camera import PinholeCamera
from visynth.sim.generate import GenerateConfig, generate
from visynth.sim.sequence.reader import load_sequence

ROOT = Path(__file__).resolve().parents[1]
SMALL = dict(frames=6, fps=10.0, width=96, height=72, quality="fast")


def tree_digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def sequences(tmp_path_factory):
    out = {}
    for preset in ("indoor", "outdoor"):
        d = tmp_path_factory.mktemp(preset)
        generate(
            GenerateConfig(preset=preset, trajectory="handheld", seed=4, **{**SMALL, "width": 128, "height": 96}),
            d / "seq",
            progress=False,
        )
        out[preset] = d / "seq"
    return out


@pytest.mark.parametrize("preset", ["indoor", "outdoor"])
def test_depth_poses_and_intrinsics_agree(sequences, preset):
    """Back-project frame k, move it into frame k+1 with the poses, compare with frame k+1's own depth."""
    seq = load_sequence(sequences[preset])
    cam = seq.camera
    errors = []
    for k in range(len(seq) - 1):
        a, b = seq[k], seq[k + 1]
        valid = a.depth > 0
        pts_a = cam.backproject(a.depth)[valid]
        T_b_a = np.linalg.inv(b.T_world_cam) @ a.T_world_cam
        pts_b = pts_a @ T_b_a[:3, :3].T + T_b_a[:3, 3]
        uv, z = cam.project(pts_b)
        u, v = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
        inside = (z > 0) & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
        d_b = b.depth[v[inside], u[inside]]
        seen = d_b > 0
        rel = np.abs(z[inside][seen] - d_b[seen]) / d_b[seen]
        assert len(rel) > 0.3 * valid.sum()
        errors.append(np.median(rel))
    assert np.median(errors) < 0.005
    # and a wrong intrinsic breaks it: the test can fail
    assert preset != "indoor" or _median_with_focal(seq, 1.2) > 0.005


def _median_with_focal(seq, factor):
    c = seq.camera
    cam = PinholeCamera(c.fx * factor, c.fy * factor, c.cx, c.cy, c.width, c.height)
    a, b = seq[0], seq[len(seq) - 1]  # the widest baseline: a wrong focal length shows most
    valid = a.depth > 0
    T_b_a = np.linalg.inv(b.T_world_cam) @ a.T_world_cam
    pts_b = cam.backproject(a.depth)[valid] @ T_b_a[:3, :3].T + T_b_a[:3, 3]
    uv, z = cam.project(pts_b)
    u, v = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
    inside = (z > 0) & (u >= 0) & (u < c.width) & (v >= 0) & (v < c.height)
    d_b = b.depth[v[inside], u[inside]]
    seen = d_b > 0
    return np.median(np.abs(z[inside][seen] - d_b[seen]) / d_b[seen])


def read_tartanair(seq_dir: Path):
    """A minimal TartanAir reader written from the format description: pose_left.txt rows are
    tx ty tz qx qy qz qw of the camera in NED (x forward, y right, z down body axes); depth .npy in metres;
    K = [[320, 0, 320], [0, 320, 240], [0, 0, 1]] at 640x480 (here: fx = W/2, cx = W/2, cy = H/2)."""
    rows = np.loadtxt(seq_dir / "pose_left.txt")
    images = sorted((seq_dir / "image_left").glob("*_left.png"))
    depths = [np.load(seq_dir / "depth_left" / p.name.replace("_left.png", "_left_depth.npy")) for p in images]
    H, W = depths[0].shape
    K = np.array([[W / 2, 0, W / 2], [0, W / 2, H / 2], [0, 0, 1.0]])
    poses = []
    for r in rows:
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(r[3:]).as_matrix()
        T[:3, 3] = r[:3]
        poses.append(T)
    return K, np.array(poses), depths


def test_tartanair_reader_sees_the_same_geometry(sequences):
    seq_dir = sequences["outdoor"]
    K, poses_ned, depths = read_tartanair(seq_dir)
    seq = load_sequence(seq_dir)
    assert np.allclose(K, seq.K)
    # World points from frame 0 in TartanAir's NED convention: body coordinates (fwd, right, down) of a pixel
    # at depth d are d * (1, (u - cx)/fx, (v - cy)/fy).
    H, W = depths[0].shape
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    d = depths[0]
    m = d > 0
    body = np.stack([d, (u - K[0, 2]) / K[0, 0] * d, (v - K[1, 2]) / K[1, 1] * d], axis=-1)[m]
    ned = body @ poses_ned[0][:3, :3].T + poses_ned[0][:3, 3]
    ours = seq.camera.backproject(seq[0].depth)[m] @ seq.poses[0][:3, :3].T + seq.poses[0][:3, 3]
    # NED world = (x, -y, -z) of ours
    assert np.allclose(ned, ours * np.array([1, -1, -1]), atol=1e-6)
    assert max(float(x.max()) for x in depths) > 50.0  # outdoor depths beyond 50 m


def test_reader_contents(sequences):
    seq = load_sequence(sequences["indoor"])
    assert len(seq) == 6 and seq.fps == 10.0
    f = seq[2]
    assert f.rgb.shape == (96, 128, 3) and f.depth.dtype == np.float32 and f.instance.dtype == np.int32
    assert np.allclose(seq.times, np.arange(6) / 10.0)
    assert np.allclose(seq.trajectory.poses(seq.times), seq.poses, atol=1e-12)
    assert set(seq.meta["intrinsics"]) == {"fx", "fy", "cx", "cy", "width", "height"}
    assert seq.meta["config"]["seed"] == 4 and seq.meta["versions"]["numpy"]
    assert len(seq.scene.objects) == seq.meta["scene"]["objects"]


def test_deterministic_and_resumes_after_sigkill(tmp_path, capsys):
    args = [
        "generate",
        "--preset",
        "indoor",
        "--trajectory",
        "handheld",
        "--frames",
        "40",
        "--fps",
        "20",
        "--width",
        "96",
        "--height",
        "72",
        "--seed",
        "9",
        "--quality",
        "fast",
        "--quiet",
    ]
    full = tmp_path / "full"
    # Only the killed run needs a process of its own; the others run in this one (the same main, without a new
    # interpreter's imports), so the resumed files also match those of another process.
    r = run_in_process(capsys, *args, "--out", full)
    assert r.returncode == 0, r.stderr
    # kill a second run mid-sequence, watching that no file under a final name is ever partial
    part = tmp_path / "part"
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "visynth", *args, "--out", str(part)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while time.time() < deadline and len(list((part / "image_left").glob("*.png"))) < 5:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = list((part / "image_left").glob("[0-9]*_left.png"))
    assert 0 < len(done) < 40, "the kill should land mid-sequence"
    for p in (part / "depth_left").glob("[0-9]*.npy"):
        np.load(p)  # never a truncated file under a final name
    for p in done:
        assert cv2.imread(str(p)) is not None
    with pytest.raises(InputError, match="incomplete"):
        load_sequence(part)
    r = run_in_process(capsys, *args, "--out", part)
    assert r.returncode == 0, r.stderr
    assert tree_digest(part) == tree_digest(full)
    # a finished sequence is left alone without --overwrite
    r = run_in_process(capsys, *args, "--out", part)
    assert r.returncode == 0 and "already complete" in r.stdout


def test_imported_mesh_is_rendered(tmp_path):
    mesh = tmp_path / "obelisk.obj"
    trimesh.creation.box(extents=(0.4, 0.4, 2.2)).export(mesh)
    cfg = GenerateConfig(preset="indoor", trajectory="orbit", seed=1, meshes=(str(mesh),), **SMALL)
    generate(cfg, tmp_path / "seq", progress=False)
    seq = load_sequence(tmp_path / "seq")
    names = [o.name for o in seq.scene.objects]
    assert any(n.startswith("mesh_0_obelisk") for n in names)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--preset", "moon"], "preset"),
        (["--width", "0"], "width"),
        (["--height", "-4"], "height"),
        (["--fx", "100", "--fy", "90"], "fx != fy"),
        (["--mesh", "/nonexistent/chair.obj"], "chair.obj"),
    ],
)
def test_bad_input_exits_2_with_one_message(tmp_path, capsys, extra, message):
    base = ["generate", "--frames", "2", "--width", "32", "--height", "24", "--quality", "fast", "--quiet"]
    if extra[0] == "--preset":  # one case in a real process: the exit status and stderr a user sees
        r = run_cli(*base, *extra, "--out", tmp_path / "o")
    else:
        r = run_in_process(capsys, *base, *extra, "--out", tmp_path / "o")
    assert r.returncode == 2, r.stderr
    assert message in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()  # nothing half-written left behind


def test_corrupt_mesh_and_foreign_out_dir(tmp_path, capsys):
    bad = tmp_path / "broken.glb"
    bad.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    base = ["generate", "--frames", "2", "--width", "32", "--height", "24", "--quality", "fast", "--quiet"]
    r = run_in_process(capsys, *base, "--mesh", bad, "--out", tmp_path / "o1")
    assert r.returncode == 2 and "broken.glb" in r.stderr and "Traceback" not in r.stderr
    r = run_in_process(capsys, *base, "--seed", "1", "--out", tmp_path / "o2")
    assert r.returncode == 0, r.stderr
    r = run_in_process(capsys, *base, "--seed", "2", "--out", tmp_path / "o2")
    assert r.returncode == 2 and "different sequence" in r.stderr
    r = run_in_process(capsys, *base, "--seed", "2", "--out", tmp_path / "o2", "--overwrite")
    assert r.returncode == 0, r.stderr


def test_config_file_keys(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("preset: outdoor\ntrajectory: drone\nframes: 3\nwidth: 40\nheight: 30\nquality: fast\n")
    r = run_in_process(capsys, "generate", "--config", cfg, "--seed", "3", "--quiet", "--out", tmp_path / "s")
    assert r.returncode == 0, r.stderr
    seq = load_sequence(tmp_path / "s")
    assert seq.meta["config"]["preset"] == "outdoor" and seq.meta["config"]["seed"] == 3 and len(seq) == 3
    cfg.write_text("preset: outdoor\nframez: 3\n")
    r = run_in_process(capsys, "generate", "--config", cfg, "--out", tmp_path / "s2")
    assert r.returncode == 2 and "framez" in r.stderr


def test_scene_command_draws_a_map(tmp_path, capsys):
    r = run_in_process(
        capsys,
        "scene",
        "--preset",
        "indoor",
        "--seed",
        "2",
        "--out",
        tmp_path / "map.png",
        "--save-scene",
        tmp_path / "scene.yaml",
    )
    assert r.returncode == 0, r.stderr
    img = cv2.imread(str(tmp_path / "map.png"))
    assert img is not None and img.shape[1] > 800
    assert (tmp_path / "scene.yaml").is_file()


def test_osmesa_gives_the_same_depth_as_egl(tmp_path):
    """OSMesa is selectable (its own process: the GL platform is fixed per process)."""
    base = [
        "generate",
        "--frames",
        "2",
        "--width",
        "48",
        "--height",
        "36",
        "--quality",
        "fast",
        "--quiet",
        "--seed",
        "3",
    ]
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    outs = {}
    for gl in ("egl", "osmesa"):
        r = subprocess.run(
            [sys.executable, "-m", "visynth", *base, "--gl", gl, "--out", str(tmp_path / gl)],
            capture_output=True,
            text=True,
            cwd=ROOT,
            env={**env},
            timeout=300,
        )
        assert r.returncode == 0, r.stderr
        outs[gl] = load_sequence(tmp_path / gl)[1].depth
    assert np.median(np.abs(outs["egl"] - outs["osmesa"])) < 1e-4


@pytest.mark.parametrize("preset", ["indoor", "outdoor"])
@pytest.mark.parametrize("kind", ["handheld", "drone", "orbit"])
def test_cameras_keep_looking_at_geometry(tmp_path, preset, kind):
    cfg = GenerateConfig(
        preset=preset, trajectory=kind, frames=10, fps=2.0, width=32, height=24, quality="fast", seed=6
    )
    generate(cfg, tmp_path / "s", progress=False)
    seq = load_sequence(tmp_path / "s")
    valid = [np.mean(f.depth > 0) for f in seq]
    assert np.median(valid) > 0.6, valid  # mostly geometry, not sky
    near = [np.mean((f.depth > 0) & (f.depth < 0.3)) for f in seq]
    assert max(near) < 0.5  # never staring into a surface from a few centimetres
