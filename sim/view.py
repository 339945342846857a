"""``visynth view SEQ``: a sequence as a rerun recording (``.rrd``, the rerun-sdk), or straight into a spawned
rerun viewer.

Timelines: ``frame`` (the frame index) and ``time`` (seconds on the sequence's camera clock). Entities:

==================================  ===========================================================================
entity                              content
==================================  ===========================================================================
``world``                           view coordinates: right-handed, z up (visynth's world)
``world/camera``                    the camera pose T_world_cam at every frame (Transform3D)
``world/camera/image``              the pinhole (K, image size, OpenCV axes: x right, y down, z forward), so the
                                    viewer draws the frustum; the RGB image at every frame
``world/camera/image/depth``        planar depth, metres (DepthImage, 0 = no surface)
``world/camera/image/instances``    instance ids (SegmentationImage), when the sequence has them
``world/camera/image/sparse/NAME``  each sparse set: its points as 2-D points coloured by depth (turbo over
                                    the set's 2nd-98th percentile), radius 1.5 px; its recipe (pattern, points,
                                    source and provenance) as properties of the entity
``world/trajectory/ground_truth``   the camera centres of every frame (LineStrips3D)
``world/trajectory/vio/NAME``       each VIO run's estimated camera centres (``vio/NAME/trajectory.tum``)
``imu/gyro``, ``imu/accel``         the IMU's measurements (Scalars, 3 series each) on the camera clock
                                    (t_cam = t_imu - timeshift_cam_imu), with SeriesLines names x, y, z
==================================  ===========================================================================

The recording opens with a layout of its own (:func:`blueprint`): the 3-D world, RGB with the sparse points,
depth, instance ids and the IMU plots. ``--every N`` logs the images of every N-th frame only (poses,
trajectories and IMU stay complete).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from visynth.base.errors import InputError
from visynth.base.io import claim_output
from visynth.imu_synth.formats import read_euroc_imu_csv
from visynth.sim.formats.tum import read_tum
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.store import read_sparse

APPLICATION_ID = "visynth"
CAMERA = "world/camera"
IMAGE = f"{CAMERA}/image"
SPARSE = f"{IMAGE}/sparse"
TRAJECTORY = "world/trajectory"


@dataclass(frozen=True)
class ViewSummary:
    path: Path | None
    frames_logged: int
    sparse_sets: tuple[str, ...]
    vio_runs: tuple[str, ...]
    imu_samples: int


def depth_colors(depth: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """(N, 3) uint8 turbo colours of ``depth`` over [lo, hi] (default: its 2nd-98th percentile)."""
    from matplotlib import colormaps

    depth = np.asarray(depth, dtype=np.float64)
    if depth.size == 0:
        return np.zeros((0, 3), np.uint8)
    lo = float(np.percentile(depth, 2)) if lo is None else lo
    hi = float(np.percentile(depth, 98)) if hi is None else hi
    t = np.clip((depth - lo) / max(hi - lo, 1e-9), 0.0, 1.0)
    return (colormaps["turbo"](t)[:, :3] * 255).round().astype(np.uint8)


def _sparse_range(seq_root: Path, name: str, frames: int) -> tuple[float, float]:
    """One colour scale per sparse set: its depths' 2nd-98th percentile over (up to 50) frames."""
    picks = np.unique(np.linspace(0, frames - 1, min(frames, 50)).round().astype(int))
    values = [d[v] for d, v in (read_sparse(seq_root, name, int(i)) for i in picks)]
    values = np.concatenate(values) if values else np.zeros(0)
    if values.size == 0:
        return 0.0, 1.0
    return float(np.percentile(values, 2)), float(np.percentile(values, 98))


def blueprint(sparse_sets: tuple[str, ...]):
    """The layout the recording opens with: the 3-D world (trajectories, frustum, depth as points), RGB with the
    sparse points over it, depth and instance ids beside it, and the IMU plots."""
    import rerun.blueprint as rrb

    sparse = [f"+ $origin/sparse/{name}" for name in sparse_sets]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="world: trajectory, camera, depth"),
            rrb.Vertical(
                rrb.Spatial2DView(origin=IMAGE, contents=["+ $origin", *sparse], name="RGB + sparse depth"),
                rrb.Spatial2DView(origin=IMAGE, contents=["+ $origin/depth", *sparse], name="depth"),
                rrb.Spatial2DView(origin=IMAGE, contents=["+ $origin/instances"], name="instance ids"),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="imu/gyro", name="gyro (rad/s)"),
                rrb.TimeSeriesView(origin="imu/accel", name="accelerometer (m/s²)"),
            ),
            column_shares=[2, 2, 1.3],
        ),
        collapse_panels=True,
    )


def write_view(seq_dir: str | Path, out: str | Path | None, spawn: bool = False, every: int = 1) -> ViewSummary:
    """Log the sequence to ``out`` (.rrd) and/or a spawned viewer."""
    import rerun as rr

    if out is None and not spawn:
        raise InputError("visynth view needs --out FILE.rrd or --spawn")
    if not isinstance(every, int) or every < 1:
        raise InputError(f"--every must be a positive integer, got {every!r}")
    seq = load_sequence(seq_dir)
    if out is not None:
        out = claim_output(out, "--out", "file", (".rrd",))
    sparse_sets = tuple(sorted(seq.meta.get("sparse", {})))
    vio_runs = tuple(sorted(p.parent.name for p in (seq.root / "vio").glob("*/trajectory.tum")))
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{APPLICATION_ID}:{seq.root.name}")
    layout = blueprint(sparse_sets)
    if out is not None:
        rec.save(str(out), default_blueprint=layout)
    elif spawn:
        rec.spawn(default_blueprint=layout)  # a viewer process of its own, fed as the frames are logged
    c, K = seq.camera, seq.K
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        IMAGE,
        rr.Pinhole(image_from_camera=K, width=c.width, height=c.height, camera_xyz=rr.ViewCoordinates.RDF),
        static=True,
    )
    centres = seq.poses[:, :3, 3]
    rec.log(f"{TRAJECTORY}/ground_truth", rr.LineStrips3D([centres], colors=[[40, 200, 80]]), static=True)
    for run in vio_runs:
        _, est = read_tum(seq.root / "vio" / run / "trajectory.tum")
        rec.log(f"{TRAJECTORY}/vio/{run}", rr.LineStrips3D([est[:, :3, 3]], colors=[[230, 90, 40]]), static=True)
    ranges = {}
    for name in sparse_sets:
        info = seq.meta["sparse"][name]
        props = {k: info[k] for k in ("pattern", "points", "source", "provenance") if k in info}
        rec.log(f"{SPARSE}/{name}", rr.AnyValues(**props), static=True)
        ranges[name] = _sparse_range(seq.root, name, len(seq))
    # The IMU goes first: it is small, and a viewer streaming the file shows its plots before the images.
    imu_samples = 0
    if (seq.root / "imu" / "imu0.csv").is_file():
        imu = read_euroc_imu_csv(seq.root / "imu" / "imu0.csv")
        shift = float(seq.meta.get("imu", {}).get("timeshift_cam_imu", 0.0))
        t_cam = imu.timestamps_s - shift
        for name, values in (("gyro", imu.gyro), ("accel", imu.accel)):
            rec.log(f"imu/{name}", rr.SeriesLines(names=["x", "y", "z"]), static=True)
            rec.send_columns(
                f"imu/{name}",
                indexes=[rr.TimeColumn("time", duration=t_cam)],
                columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64)),
            )
        imu_samples = len(t_cam)
    logged = 0
    for i in range(len(seq)):
        rec.set_time("frame", sequence=i)
        rec.set_time("time", duration=float(seq.times[i]))
        T = seq.poses[i]
        rec.log(CAMERA, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        if i % every:
            continue
        frame = seq[i]
        rec.log(IMAGE, rr.Image(frame.rgb))
        rec.log(f"{IMAGE}/depth", rr.DepthImage(frame.depth, meter=1.0))
        if frame.instance is not None:
            rec.log(f"{IMAGE}/instances", rr.SegmentationImage(frame.instance.astype(np.uint32)))
        for name in sparse_sets:
            depth, valid = read_sparse(seq.root, name, i)
            v, u = np.nonzero(valid)
            # pixel centres are at integer coordinates (docs/design.md §3); rerun's are at +0.5
            rec.log(
                f"{SPARSE}/{name}",
                rr.Points2D(np.stack([u, v], axis=1) + 0.5, colors=depth_colors(depth[v, u], *ranges[name]), radii=1.5),
            )
        logged += 1
    rec.flush()
    rec.disconnect()
    if spawn and out is not None:  # the recording is complete on disk: open it in rerun's viewer
        import subprocess
        import sys

        subprocess.Popen([sys.executable, "-m", "rerun", str(out)])
    return ViewSummary(Path(out) if out is not None else None, logged, sparse_sets, vio_runs, imu_samples)
