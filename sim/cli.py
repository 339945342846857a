"""sim's subcommands: generate, scene (and, wired from their modules, the sequence-level sensor commands)."""

from __future__ import annotations

import argparse
from pathlib import Path

from visynth.base.cli import (
    add_command,
    add_overwrite_argument,
    add_quiet_argument,
    add_seed_argument,
    add_sequence_argument,
)


def _add_generate(sub) -> None:
    p = add_command(
        sub,
        "generate",
        _run_generate,
        help="render one RGB-D sequence along a smooth camera trajectory",
        description="Render one sequence (TartanAir-style layout plus trajectory and meta.json) "
        "directly into --out. Flags override the same keys of --config.",
    )
    p.add_argument("--config", type=Path, help="YAML file with the same keys as the flags")
    p.add_argument(
        "--preset", help="scene family: indoor | outdoor (furnished rooms, streets) | indoor-basic | outdoor-basic"
    )
    p.add_argument(
        "--clutter",
        type=float,
        help="small objects in the indoor / outdoor worlds: 0 none, 1 lived-in (default), up to 5",
    )
    p.add_argument(
        "--exposure",
        help="auto (metered per frame as a camera does; the default; Blender tone-maps with AgX) | fixed (as rendered)",
    )
    p.add_argument("--trajectory", help="handheld | drone | orbit")
    p.add_argument("--frames", type=int)
    p.add_argument("--fps", type=float)
    p.add_argument("--width", type=int)
    p.add_argument("--height", type=int)
    p.add_argument("--fx", type=float, help="focal length in pixels (default width/2)")
    p.add_argument("--fy", type=float, help="default fx; MuJoCo needs fy == fx")
    p.add_argument("--cx", type=float, help="principal point x in pixels (default width/2)")
    p.add_argument("--cy", type=float, help="principal point y in pixels (default height/2)")
    add_seed_argument(p, "root seed: motion, IMU noise, sparse draws (and the scene)")
    p.add_argument(
        "--scene-seed", type=int, help="the scene's own seed (default: --seed): several sequences, one scene"
    )
    p.add_argument("--renderer", help="mujoco (default) | blender")
    p.add_argument("--quality", help="fast (no shadows, no anti-aliasing) | default")
    p.add_argument("--gl", help="MuJoCo OpenGL platform: egl (default) | osmesa")
    p.add_argument("--samples", type=int, help="path-tracing samples (blender)")
    p.add_argument("--engine", help="blender engine: cycles (default) | eevee | workbench")
    p.add_argument("--denoise", action="store_true", default=None, help="blender/cycles: denoise with OpenImageDenoise")
    p.add_argument(
        "--realism",
        type=Path,
        help="YAML of sim.realism settings: noise, exposure, motion blur, "
        "rolling shutter, active-stereo depth artefacts",
    )
    p.add_argument("--trajectory-file", help="a TUM trajectory (t tx ty tz qx qy qz qw) to fit a spline to and follow")
    p.add_argument(
        "--assets",
        help="a folder of OBJ/GLB/PLY meshes (+ optional assets.yaml: category, scale, "
        "placement floor|wall|surface) to scatter into the scene",
    )
    p.add_argument(
        "--mesh", action="append", dest="meshes", help="add a mesh file (OBJ/GLB/PLY) to the scene; repeatable"
    )
    p.add_argument("--imu", help="simulate an IMU: preset ideal | euroc | d435i | d455, or a Kalibr imu.yaml")
    p.add_argument("--imu-rate", type=float, help="IMU rate in Hz (default: the preset's update_rate)")
    p.add_argument(
        "--sparse",
        action="append",
        metavar="SPEC",
        help=(
            "sparse depth PATTERN:POINTS[:SOURCE[:NAME]], e.g. vins:150:gt, "
            "or vio:POINTS[:NAME] (the GTSAM VIO on vins tracks); repeatable"
        ),
    )
    p.add_argument("--out", type=Path, required=True, help="the sequence folder to write")
    add_overwrite_argument(p, "replace a finished or different sequence in --out")
    add_quiet_argument(p)


def _generate_config(args: argparse.Namespace):
    from visynth.base.config import flag_values
    from visynth.sim.generate import GenerateConfig

    # Every GenerateConfig key whose flag is given; realism is a file of settings, read below.
    given = {k: v for k, v in flag_values(GenerateConfig, args).items() if k != "realism" and v is not None}
    if getattr(args, "realism", None) is not None:
        from visynth.base.io import read_yaml_mapping

        given["realism"] = read_yaml_mapping(args.realism, "realism settings file")
    if args.config is not None:
        return GenerateConfig.from_file(args.config, **given)
    return GenerateConfig.from_dict(given, source="command line")


def _run_generate(args: argparse.Namespace) -> int:
    from visynth.sim.generate import generate

    config = _generate_config(args)
    result = generate(config, args.out, overwrite=args.overwrite, progress=not args.quiet)
    if result.already_complete:
        print(f"{result.path}: already complete (use --overwrite to render it again)")
    else:
        resumed = f", resumed after {result.resumed} finished frames" if result.resumed else ""
        print(f"wrote {result.path}: {result.rendered} frames rendered{resumed}")
    return 0


def _add_scene(sub) -> None:
    p = add_command(sub, "scene", _run_scene, "draw a top-down map of a procedural scene with a sample view")
    p.add_argument("--preset", required=True, help="indoor | outdoor | indoor-basic | outdoor-basic")
    add_seed_argument(p, default=0)
    p.add_argument("--trajectory", default="handheld", help="the path drawn on the map: handheld | drone | orbit")
    p.add_argument("--seconds", type=float, default=20.0, help="length of the drawn path")
    p.add_argument("--save-scene", type=Path, help="also write the scene description (.yaml or .json)")
    p.add_argument("--out", type=Path, required=True, help="PNG file to write")


def _run_scene(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from visynth.base.io import atomic_path, claim_output
    from visynth.scenes.families import make_scene
    from visynth.scenes.io import save_scene
    from visynth.scenes.plot import draw_top_down
    from visynth.sim.camera import PinholeCamera
    from visynth.sim.motion import MotionSettings, generate_trajectory
    from visynth.sim.render.base import RenderSettings, open_renderer

    claim_output(args.out, "--out", "file", (".png",))
    if args.save_scene is not None:
        claim_output(args.save_scene, "--save-scene", "file", (".yaml", ".yml", ".json"))
    scene = make_scene(args.preset, args.seed)
    traj = generate_trajectory(scene, MotionSettings(args.trajectory, args.seconds), args.seed)
    ts = np.linspace(traj.t_start, traj.t_end, 400)
    sample = traj.evaluate(ts)
    camera = PinholeCamera.default_for(320, 240)
    k = len(ts) // 3
    renderer = open_renderer("mujoco", scene, camera, RenderSettings("default"))
    try:
        view = renderer.render(sample.T_world_cam[k])
    finally:
        renderer.close()

    fig = plt.figure(figsize=(13, 5.2))
    ax = fig.add_subplot(1, 3, 1)
    draw_top_down(ax, scene)
    ax.plot(sample.p_world[:, 0], sample.p_world[:, 1], color="tab:red", linewidth=1.2, label=f"{args.trajectory} path")
    p = sample.p_world[k]
    fwd = sample.R_world_body[k][:, 2]
    half = np.arctan(camera.width / (2 * camera.fx))
    reach = 0.15 * np.ptp(ax.get_xlim())
    for s in (-1, 1):
        c, sn = np.cos(s * half), np.sin(s * half)
        d = np.array([c * fwd[0] - sn * fwd[1], sn * fwd[0] + c * fwd[1]])
        d /= max(np.linalg.norm(d), 1e-9)
        ax.plot([p[0], p[0] + reach * d[0]], [p[1], p[1] + reach * d[1]], color="tab:blue", linewidth=1.5)
    ax.plot(*p[:2], "o", color="tab:blue", label="sample view")
    ax.legend(loc="lower right", fontsize=7)
    ax2 = fig.add_subplot(1, 3, 2)
    ax2.imshow(view.rgb)
    ax2.set_title(f"sample view (t = {ts[k]:.1f} s)")
    ax2.axis("off")
    ax3 = fig.add_subplot(1, 3, 3)
    d = np.where(view.depth > 0, view.depth, np.nan)
    im = ax3.imshow(d, cmap="turbo")
    ax3.set_title("planar depth [m] (white: sky)")
    ax3.axis("off")
    fig.colorbar(im, ax=ax3, fraction=0.035)
    fig.tight_layout()
    with atomic_path(args.out) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    if args.save_scene:
        save_scene(scene, args.save_scene)
    print(f"wrote {args.out}")
    return 0


def _add_imu(imu) -> None:
    p = add_command(
        imu, "synth", _run_imu_synth, "(re)simulate a sequence's IMU from its trajectory, without rendering"
    )
    add_sequence_argument(p)
    p.add_argument("--preset", required=True, help="ideal | euroc | d435i | d455, or a Kalibr imu.yaml path")
    p.add_argument("--rate", type=float, help="IMU rate in Hz (default: the preset's update_rate)")
    add_seed_argument(p, "noise seed (default: the sequence's root seed)")
    p.add_argument(
        "--time-shift",
        type=float,
        help="Kalibr timeshift_cam_imu in s (t_imu = t_cam + shift); default: the sequence's recorded one (0 if none)",
    )
    p = add_command(
        imu, "check", _run_imu_check, "preintegrate the recorded IMU between frames with GTSAM; errors vs ground truth"
    )
    add_sequence_argument(p)


def _run_imu_synth(args: argparse.Namespace) -> int:
    from visynth.sim.imu import synthesize
    from visynth.sim.sequence.meta import read_meta

    # A re-synthesis keeps the recorded rig (extrinsics and time shift) unless a flag changes it.
    meta = read_meta(args.sequence) or {}
    rig = meta.get("imu") or {}
    shift = args.time_shift if args.time_shift is not None else rig.get("timeshift_cam_imu", 0.0)
    entry = synthesize(args.sequence, args.preset, args.rate, args.seed, rig.get("T_cam_imu"), shift)
    print(f"{args.sequence}/imu: {entry['samples']} samples at {entry['rate_hz']:g} Hz ({entry['preset']})")
    return 0


def _run_imu_check(args: argparse.Namespace) -> int:
    import numpy as np

    from visynth.sim.imu import check

    e = check(args.sequence)
    print(
        f"{args.sequence}: GTSAM preintegration over {len(e.rotation_rad)} frame intervals "
        f"({np.median(np.diff(e.t_end)) * 1000:.1f} ms each)"
    )
    print(f"  rotation error  mean {np.mean(e.rotation_rad):.3e} rad   max {np.max(e.rotation_rad):.3e} rad")
    print(f"  position error  mean {np.mean(e.position_m):.3e} m     max {np.max(e.position_m):.3e} m")
    print(f"  velocity error  mean {np.mean(e.velocity_m_s):.3e} m/s   max {np.max(e.velocity_m_s):.3e} m/s")
    return 0


def _add_sparsify(sub) -> None:
    p = add_command(
        sub,
        "sparsify",
        _run_sparsify,
        help="VIO-like sparse metric depth for a sequence (VOID encoding)",
        description="Tracks features (vins, xivo) or samples a pattern (uniform, grid, clustered, "
        "lidar, edges) and writes sparse/NAME/{depth,validity}/000000.png, settings.json "
        "and stats.json into the sequence.",
    )
    add_sequence_argument(p)
    p.add_argument("--pattern", required=True, help="vins | xivo | truth | uniform | grid | clustered | lidar | edges")
    p.add_argument("--points", type=int, required=True, help="exact count (samplers) or max features (trackers)")
    p.add_argument("--source", default="gt", help="gt | triangulated | vio (trackers only; vio: see `visynth vio`)")
    p.add_argument("--name", help="folder name under sparse/ (default PATTERN_POINTS_SOURCE)")
    p.add_argument("--params", type=Path, help="YAML with pattern_params / source_params mappings")
    p.add_argument("--report", action="store_true", help="draw points over frames and the statistics plots")
    add_overwrite_argument(p)
    add_quiet_argument(p, help=None)


def _run_sparsify(args: argparse.Namespace) -> int:
    from visynth.base.config import dataclass_from_mapping
    from visynth.base.io import read_yaml_mapping
    from visynth.sim.sparse.params import ParamsFile
    from visynth.sim.sparse.store import sparsify_sequence

    params = ParamsFile()
    if args.params is not None:
        file = read_yaml_mapping(args.params, "sparse parameter file")
        params = dataclass_from_mapping(ParamsFile, file, str(args.params))
    name = args.name or f"{args.pattern}_{args.points}_{args.source}"
    s = sparsify_sequence(
        args.sequence,
        name,
        args.pattern,
        args.points,
        args.source,
        params.pattern_params,
        params.source_params,
        overwrite=args.overwrite,
        progress=not args.quiet,
        report=args.report,
    )
    from visynth.sim.sparse.stats import describe

    print(f"{args.sequence}/sparse/{name}: {describe(s)}")
    return 0


def _add_export(sub) -> None:
    from visynth.sim.formats.stamps import EPOCH_OFFSET_NS

    p = add_command(
        sub,
        "export",
        _run_export,
        help="write a sequence as EuRoC/ASL, a ROS 1 or ROS 2 bag, Kalibr or OpenVINS yaml, TUM, VOID or TartanAir",
        description="Write SEQ in a layout a third-party tool reads (docs/formats.md).",
    )
    from visynth.base.registry import describe
    from visynth.sim.export import FORMATS, ROS2_STORAGES
    from visynth.sim.sparse.void_export import ListRule

    add_sequence_argument(p, "a sequence folder (for void also a dataset build)")
    p.add_argument("--format", required=True, help=describe(FORMATS))
    p.add_argument("--sparse", help="the sparse set to export (void)")
    p.add_argument(
        "--storage", default="mcap", help=f"ros2: the bag's storage, {' | '.join(ROS2_STORAGES)} (default mcap)"
    )
    rule = ListRule()
    p.add_argument(
        "--void-min-points",
        type=int,
        default=rule.min_points,
        help=f"void: list only frames with at least this many sparse points in the depth range "
        f"(default {rule.min_points}, VI-Depth's assertion)",
    )
    p.add_argument(
        "--void-depth-range",
        type=float,
        nargs=2,
        metavar=("MIN", "MAX"),
        default=(rule.min_depth_m, rule.max_depth_m),
        help=f"void: the open range of depths (m) that count (default {rule.min_depth_m:g} {rule.max_depth_m:g}, "
        "VI-Depth's VOID evaluation)",
    )
    p.add_argument(
        "--split", help="void: the list a single sequence goes to (default: its dataset build's split, else test)"
    )
    p.add_argument(
        "--time-offset-ns",
        type=int,
        default=EPOCH_OFFSET_NS,
        help=f"added to every exported stamp; >= 1e9 (default {EPOCH_OFFSET_NS}: a fixed epoch, so "
        "names have 19 digits and no stamp is ROS's unset 0)",
    )
    p.add_argument("--out", type=Path, required=True)


def _run_export(args: argparse.Namespace) -> int:
    from visynth.sim.export import export
    from visynth.sim.sparse.void_export import ListRule

    rule = ListRule(args.void_min_points, *args.void_depth_range)
    path = export(
        args.sequence, args.format, args.out, args.sparse, args.time_offset_ns, args.split, rule, args.storage
    )
    print(f"wrote {path}")
    if args.format in ("euroc", "rosbag", "ros2", "tum", "void"):
        print(f"  stamps: the sequence clock + {args.time_offset_ns} ns (--time-offset-ns)")
    if args.format == "void":
        from visynth.sim.sparse.void_export import read_note

        for name, s in sorted(read_note(path)["sequences"].items()):
            left = len(s["too_few_points"])
            print(
                f"  {name}: {s['split']}, {s['listed']} of {s['frames']} frames listed"
                + (f" ({left} with {rule.describe()} left out; see {path / 'visynth_export.json'})" if left else "")
            )
    return 0


def _add_view(sub) -> None:
    p = add_command(
        sub,
        "view",
        _run_view,
        help="a sequence as a rerun recording (.rrd), or in a spawned rerun viewer",
        description="RGB, depth and instance ids per frame, every sparse set as points coloured by depth, the "
        "camera trajectory and frustum, the IMU plots and any VIO trajectory beside the ground truth "
        "(docs/formats.md#rerun-recording-visynth-view).",
    )
    add_sequence_argument(p, "a sequence folder")
    p.add_argument("--out", type=Path, help="the recording to write (FILE.rrd); open it with `rerun FILE.rrd`")
    p.add_argument("--spawn", action="store_true", help="also open rerun's viewer (needs a display)")
    p.add_argument("--every", type=int, default=1, help="log the images of every N-th frame (default 1: all)")


def _run_view(args: argparse.Namespace) -> int:
    from visynth.sim.view import write_view

    s = write_view(args.sequence, args.out, spawn=args.spawn, every=args.every)
    where = f"wrote {s.path}" if s.path else "sent to the viewer"
    print(
        f"{where}: {s.frames_logged} frames, sparse sets {', '.join(s.sparse_sets) or 'none'}, "
        f"VIO runs {', '.join(s.vio_runs) or 'none'}, {s.imu_samples} IMU samples"
    )
    return 0


def register(sub, imu_commands) -> None:
    """sim's commands; ``imu_commands`` is the ``imu`` command's subparsers (from imu_synth.cli), to which the
    sequence-level ``imu synth`` and ``imu check`` are added."""
    _add_generate(sub)
    _add_scene(sub)
    _add_imu(imu_commands)
    _add_sparsify(sub)
    _add_export(sub)
    _add_view(sub)
