"""``visynth vio SEQ``: run the VIO on a sequence's tracks and IMU; writes the sparse set ``sparse/NAME/`` (depth
from the VIO's landmarks) and ``vio/NAME/`` (trajectory.tum, report.json, report.png)."""

from __future__ import annotations

import argparse
from pathlib import Path

from visynth.base.cli import add_command, add_overwrite_argument, add_quiet_argument, add_sequence_argument


def register(sub) -> None:
    p = add_command(
        sub,
        "vio",
        _run,
        help="GTSAM fixed-lag visual-inertial odometry on a sequence: sparse depth + trajectory + report",
        description="Tracks the frames, runs a sliding-window VIO (CombinedImuFactor + projection factors, "
        "iSAM2 fixed lag) on the tracks and the sequence's IMU, and writes sparse/NAME (depth of "
        "the landmarks in the estimated camera frame) and vio/NAME/{trajectory.tum,report.json,"
        "report.png}. See docs/vio.md.",
    )
    add_sequence_argument(p)
    p.add_argument(
        "--tracker",
        default="vins",
        choices=("vins", "xivo", "truth"),
        help="front end: vins, xivo, or truth (perfect associations, projections of true 3-D points)",
    )
    p.add_argument("--points", type=int, default=150, help="the tracker's max features (default 150)")
    p.add_argument(
        "--name", help="name of the sparse set and of vio/NAME (default vio_POINTS for vins, else vio_TRACKER_POINTS)"
    )
    p.add_argument(
        "--init",
        choices=("gt", "visual-inertial"),
        help="gt (default): the true first state; visual-inertial: from nothing",
    )
    p.add_argument("--params", type=Path, help="YAML of VIO settings (vio.params.VioParams keys)")
    p.add_argument("--tracker-params", type=Path, help="YAML of the tracker's settings")
    add_overwrite_argument(p)
    add_quiet_argument(p, help=None)


def _run(args: argparse.Namespace) -> int:
    from visynth.base.io import read_yaml_mapping
    from visynth.sim.sparse.store import sparsify_sequence
    from visynth.vio.params import VioParams

    params = VioParams.from_file(args.params, init=args.init)
    tracker_params = read_yaml_mapping(args.tracker_params, "tracker params file") if args.tracker_params else None
    name = args.name or (f"vio_{args.points}" if args.tracker == "vins" else f"vio_{args.tracker}_{args.points}")
    summary = sparsify_sequence(
        args.sequence,
        name,
        args.tracker,
        args.points,
        "vio",
        tracker_params,
        params,
        overwrite=args.overwrite,
        progress=not args.quiet,
    )
    import json

    report = json.loads((Path(args.sequence) / "vio" / name / "report.json").read_text())
    tr, c = report.get("trajectory", {}), report["counts"]
    ppf = summary.get("points_per_frame", {})
    if tr:
        print(
            f"{args.sequence}/vio/{name}: ATE {1e3 * tr['ate_se3_rmse_m']:.1f} mm SE(3), "
            f"{1e3 * tr['ate_sim3_rmse_m']:.1f} mm "
            f"Sim(3) over {tr['path_length_m']:.2f} m ({tr['ate_se3_percent_of_path']:.2f} %); scale error "
            f"{tr['scale_error_percent']:+.2f} %"
        )
    print(
        f"  {ppf.get('mean', 0):.1f} points per frame; keyframes {c['keyframes']}, outliers "
        f"{c['outliers_gate'] + c['outliers_after_solve']}, re-initialisations {c['reinitialisations']}, tracking lost "
        f"{c['tracking_lost']}, frames without tracks {c['frames_without_tracks']}; back end "
        f"{report['time_per_frame_ms']['mean']:.1f} ms/frame"
    )
    return 0
