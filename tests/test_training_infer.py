"""training.infer (`visynth infer`): outputs agree with each other and with GA, bad input ends in exit status 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

import visynth.cli
from visynth.base.errors import InputError
from visynth.sim.formats.void import write_depth_png, write_validity_png
from visynth.sim.generate import GenerateConfig, generate
from visynth.sim.sequence.layout import depth_path, image_path, seg_path
from visynth.training.align import DepthRange, fit_global_alignment, sparse_inverse_depth
from visynth.training.inputs import NetworkSize
from visynth.training.mono.coherent import FrameView
from visynth.training.mono.spec import make_estimator
from visynth.training.sml import ScaleMapLearner, save_checkpoint
from visynth.training.sources import DatasetArg, open_frames, resolve_sparse

REPO = Path(__file__).resolve().parents[1]
H = W = 64  # multiples of 32: the network runs at the image's own size
NORM = {"ga_mean": 0.4, "ga_std": 0.2, "scaffold_mean": 0.45, "scaffold_std": 0.25}


@pytest.fixture(scope="module")
def frame(tmp_path_factory):
    """An RGB image, a ground-truth depth (a tilted plane with a box), and 80 sparse points of it (VOID PNGs)."""
    root = tmp_path_factory.mktemp("frame")
    rng = np.random.default_rng(0)
    rows = np.arange(H, dtype=np.float32)[:, None] * np.ones((1, W), np.float32)
    depth = 1.0 + 3.0 * rows / H
    depth[20:40, 20:44] = 1.2
    depth = (np.round(depth * 256) / 256).astype(np.float32)  # exact in VOID's encoding
    rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    valid = np.zeros((H, W), bool)
    valid.flat[rng.choice(H * W, 80, replace=False)] = True
    cv2.imwrite(str(root / "frame.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    write_depth_png(root / "sparse.png", np.where(valid, depth, 0))
    write_validity_png(root / "validity.png", valid)
    np.save(root / "gt.npy", depth)
    return {"root": root, "rgb": rgb, "depth": depth, "valid": valid}


def checkpoint(path: Path, zero_head: bool = False, stats: bool = True) -> Path:
    torch.manual_seed(0)
    model = ScaleMapLearner(depth_range=(0.1, 8.0))
    if zero_head:  # r = 0 everywhere: scales = ReLU(1 + 0) = 1, so the SML returns its GA input
        last = model.scratch.output_conv.output_conv[4]
        torch.nn.init.zeros_(last.weight)
        torch.nn.init.zeros_(last.bias)
    save_checkpoint(model, path)
    if stats:
        content = torch.load(path, weights_only=True)
        content["hyper_parameters"]["normalization"] = NORM
        content["hyper_parameters"]["data"] = {"valid_range": [0.2, 5.0]}
        torch.save(content, path)
    return path


def run(frame, out: Path, ckpt: Path, *extra: str) -> int:
    root = frame["root"]
    return visynth.cli.main(
        [
            "infer",
            "--checkpoint",
            str(ckpt),
            "--image",
            str(root / "frame.png"),
            "--sparse",
            str(root / "sparse.png"),
            "--validity",
            str(root / "validity.png"),
            "--gt-depth",
            str(root / "gt.npy"),
            "--out",
            str(out),
            *extra,
        ]
    )


def expected_ga_depth(frame, sparse_valid=None) -> np.ndarray:
    mono = make_estimator("simulated", seed=0).predict(frame["rgb"], name="frame", depth=frame["depth"])
    valid = frame["valid"] if sparse_valid is None else sparse_valid
    sparse_inv, valid = sparse_inverse_depth(np.where(valid, frame["depth"], 0), valid, DepthRange(0.2, 5.0))
    fit = fit_global_alignment(mono, sparse_inv, valid)
    return 1.0 / np.clip(fit.scale * mono + fit.shift, 1 / 8.0, 1 / 0.1)


def test_infer_writes_agreeing_png_npy_picture_and_points(frame, tmp_path):
    ckpt = checkpoint(tmp_path / "sml.ckpt")
    assert run(frame, tmp_path / "out", ckpt, "--intrinsics", "60,60,31.5,31.5") == 0
    out = tmp_path / "out"
    depth = np.load(out / "frame_depth.npy")
    png = cv2.imread(str(out / "frame_depth_mm.png"), cv2.IMREAD_UNCHANGED)
    assert png.dtype == np.uint16 and png.shape == depth.shape == (H, W)
    assert np.abs(png / 1000.0 - depth).max() <= 0.0005 + 1e-6  # one rounding to the nearest mm
    assert depth.min() >= 0.1 - 1e-6 and depth.max() <= 8.0 + 1e-4  # the VOID clamp
    np.testing.assert_allclose(np.load(out / "frame_ga_depth.npy"), expected_ga_depth(frame), rtol=1e-5)
    picture = cv2.imread(str(out / "frame_picture.png"))
    assert picture is not None and picture.shape[1] > 3 * picture.shape[0]  # four panels side by side
    summary = json.loads((out / "frame_result.json").read_text())
    assert summary["mono_is_stand_in"] and "stand-in" in summary["mono"]
    assert summary["sparse_points"] == 80 and not summary["degenerate"] and summary["normalization"] == NORM
    data = (out / "frame_points.ply").read_bytes()
    header, body = data.split(b"end_header\n")
    assert b"element vertex 4096" in header
    vertices = np.frombuffer(
        body, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")]
    )
    k = 5 * W + 7  # pixel (row 5, column 7)
    assert vertices["z"][k] == pytest.approx(depth[5, 7], rel=1e-6)
    assert vertices["x"][k] == pytest.approx((7 - 31.5) / 60 * depth[5, 7], rel=1e-5)
    assert tuple(vertices[["r", "g", "b"]][k]) == tuple(frame["rgb"][5, 7])


def test_with_a_zero_residual_head_the_sml_returns_the_ga_depth(frame, tmp_path):
    ckpt = checkpoint(tmp_path / "zero.ckpt", zero_head=True, stats=False)  # as official files: no statistics
    norm = ",".join(str(NORM[k]) for k in ("ga_mean", "ga_std", "scaffold_mean", "scaffold_std"))
    assert run(frame, tmp_path / "out", ckpt, "--norm", norm, "--valid-range", "0.2,5.0") == 0
    sml = np.load(tmp_path / "out" / "frame_depth.npy")
    np.testing.assert_allclose(sml, np.load(tmp_path / "out" / "frame_ga_depth.npy"), rtol=1e-6)


def test_too_few_sparse_points_fall_back_to_identity_and_are_reported(frame, tmp_path, capsys):
    two = np.zeros((H, W), bool)
    two[10, 10] = two[50, 40] = True
    write_depth_png(tmp_path / "sparse2.png", np.where(two, frame["depth"], 0))
    ckpt = checkpoint(tmp_path / "sml.ckpt")
    code = visynth.cli.main(
        [
            "infer",
            "--checkpoint",
            str(ckpt),
            "--image",
            str(frame["root"] / "frame.png"),
            "--sparse",
            str(tmp_path / "sparse2.png"),
            "--gt-depth",
            str(frame["root"] / "gt.npy"),
            "--out",
            str(tmp_path / "out"),
        ]
    )
    assert code == 0 and "fell back to the identity" in capsys.readouterr().out
    summary = json.loads((tmp_path / "out" / "frame_result.json").read_text())
    assert summary["degenerate"] and summary["ga"]["status"] == "TOO_FEW_POINTS"
    assert (summary["ga"]["scale"], summary["ga"]["shift"]) == (1.0, 0.0)
    mono = make_estimator("simulated", seed=0).predict(frame["rgb"], name="frame", depth=frame["depth"])
    np.testing.assert_allclose(
        np.load(tmp_path / "out" / "frame_ga_depth.npy"), 1 / np.clip(mono, 1 / 8, 10), rtol=1e-6
    )


def test_bad_input_is_one_clear_message_and_exit_status_2(frame, tmp_path, capsys):
    good = checkpoint(tmp_path / "sml.ckpt")
    root = frame["root"]

    def fails(code: int, needle: str) -> None:
        assert code == 2
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err, err

    write_depth_png(tmp_path / "small.png", np.zeros((32, 32), np.float32))
    fails(
        visynth.cli.main(
            [
                "infer",
                "--checkpoint",
                str(good),
                "--image",
                str(root / "frame.png"),
                "--sparse",
                str(tmp_path / "small.png"),
                "--gt-depth",
                str(root / "gt.npy"),
                "--out",
                str(tmp_path / "o"),
            ]
        ),
        "must have the same size",
    )

    nan = frame["depth"].copy()
    nan[3, 3] = np.nan
    np.save(tmp_path / "nan.npy", nan)
    fails(
        visynth.cli.main(
            [
                "infer",
                "--checkpoint",
                str(good),
                "--image",
                str(root / "frame.png"),
                "--sparse",
                str(root / "sparse.png"),
                "--gt-depth",
                str(tmp_path / "nan.npy"),
                "--out",
                str(tmp_path / "o"),
            ]
        ),
        "NaN",
    )

    content = torch.load(good, weights_only=True)
    content["state_dict"]["model.extra_head.weight"] = torch.zeros(1)
    torch.save(content, tmp_path / "foreign.ckpt")
    fails(run(frame, tmp_path / "o", tmp_path / "foreign.ckpt"), "foreign key(s): model.extra_head.weight")

    fails(
        visynth.cli.main(
            [
                "infer",
                "--checkpoint",
                str(good),
                "--image",
                str(tmp_path / "absent.png"),
                "--sparse",
                str(root / "sparse.png"),
                "--gt-depth",
                str(root / "gt.npy"),
                "--out",
                str(tmp_path / "o"),
            ]
        ),
        "absent.png: image not found",
    )
    fails(run(frame, tmp_path / "o", checkpoint(tmp_path / "plain.ckpt", stats=False)), "--norm")
    fails(
        visynth.cli.main(
            [
                "infer",
                "--checkpoint",
                str(good),
                "--image",
                str(root / "frame.png"),
                "--sparse",
                str(root / "sparse.png"),
                "--out",
                str(tmp_path / "o"),
            ]
        ),
        "--gt-depth",
    )
    fails(run(frame, tmp_path / "o", good, "--mono", "midas_small"), "needs a midas_v21_small_256.pt")


def test_the_command_exits_2_without_a_traceback(frame, tmp_path):
    root = frame["root"]
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "visynth",
            "infer",
            "--checkpoint",
            str(tmp_path / "none.ckpt"),
            "--image",
            str(root / "frame.png"),
            "--sparse",
            str(root / "sparse.png"),
            "--out",
            str(tmp_path / "o"),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert done.returncode == 2
    assert "none.ckpt: checkpoint not found" in done.stderr and "Traceback" not in done.stderr


def _with_train_size(path: Path, train_size) -> Path:
    content = torch.load(path, weights_only=True)
    content["hyper_parameters"]["data"]["train_size"] = list(train_size)
    torch.save(content, path)
    return path


def test_network_size_covers_the_train_size_as_the_training_crops_did():
    train = NetworkSize.parse("train")
    assert train.resolve((192, 256), (96, 128)) == (96, 128)  # the 2x case: scored at the scale it learned
    assert train.resolve((480, 640), (384, 384)) == (384, 512)  # covered, aspect kept, multiples of 32
    assert train.resolve((100, 150), (32, 64)) == (32, 64)
    assert train.resolve((100, 150), None) == (96, 160)  # no record: native, rounded to the stride
    assert NetworkSize.parse("native").resolve((192, 256), (96, 128)) == (192, 256)
    assert NetworkSize.parse("64x96").resolve((192, 256), (96, 128)) == (64, 96)
    for bad in ("30x32", "big", "0x32"):
        with pytest.raises(InputError, match="--network-size"):
            NetworkSize.parse(bad)


def test_infer_runs_at_the_checkpoints_train_scale_by_default_and_says_so(frame, tmp_path):
    ckpt = _with_train_size(checkpoint(tmp_path / "half.ckpt"), (32, 32))  # learned at half this frame's scale
    results = {}
    sizes = (("train", ()), ("fixed", ("--network-size", "32x32")), ("native", ("--network-size", "native")))
    for name, extra in sizes:
        assert run(frame, tmp_path / name, ckpt, *extra) == 0
        summary = json.loads((tmp_path / name / "frame_result.json").read_text())
        results[name] = (summary["network"], np.load(tmp_path / name / "frame_depth.npy"))
    assert results["train"][0]["sizes_used"] == [[32, 32, 1]] and results["train"][0]["train_size"] == [32, 32]
    assert "training scale" in results["train"][0]["note"]
    assert results["native"][0]["sizes_used"] == [[64, 64, 1]] and "native" in results["native"][0]["note"]
    np.testing.assert_array_equal(results["train"][1], results["fixed"][1])
    assert not np.allclose(results["train"][1], results["native"][1])  # another scale is another input
    assert run(frame, tmp_path / "bad", ckpt, "--network-size", "30x32") == 2


def test_infer_gives_the_stand_in_the_instance_ids_of_a_sequence_frame(tmp_path):
    seq = tmp_path / "seq"
    generate(
        GenerateConfig(
            preset="indoor", frames=1, width=64, height=64, quality="fast", seed=3, sparse=("uniform:60:gt",)
        ),
        seq,
        progress=False,
    )
    ckpt = checkpoint(tmp_path / "sml.ckpt")
    image, depth, ids = image_path(seq, 0), np.load(depth_path(seq, 0)), np.load(seg_path(seq, 0))
    assert len(np.unique(ids)) > 1
    sparse = seq / "sparse" / "uniform_60_gt" / "depth" / "000000.png"
    gt = tmp_path / "gt.npy"
    np.save(gt, depth)
    base = ["infer", "--checkpoint", str(ckpt), "--image", str(image), "--sparse", str(sparse), "--gt-depth", str(gt)]
    assert visynth.cli.main([*base, "--out", str(tmp_path / "found")]) == 0
    summary = json.loads((tmp_path / "found" / f"{image.stem}_result.json").read_text())
    assert summary["instances"] == str(seg_path(seq, 0))
    np.save(tmp_path / "one_object.npy", np.zeros_like(ids))
    one_object = ["--instances", str(tmp_path / "one_object.npy")]
    assert visynth.cli.main([*base, *one_object, "--out", str(tmp_path / "one")]) == 0
    rgb = cv2.cvtColor(cv2.imread(str(image)), cv2.COLOR_BGR2RGB)
    # The stand-in seeds its errors by the frame's name: infer names a sequence's frame as eval does.

    dataset = DatasetArg.parse(f"visynth:{tmp_path}")
    evaluated = next(iter(open_frames(dataset, resolve_sparse(dataset, "uniform:60:gt"), None, 1, seed=0)))
    assert evaluated.mono_name == "seq_000000"
    # ... and gives it the frame's view as eval does, so the errors anchored to the world are the same too

    s = evaluated.sample
    view = FrameView("seq", evaluated.time_s, s.pose, s.K)
    for out, instances in (("found", ids), ("one", np.zeros_like(ids))):
        mono = make_estimator("simulated", seed=0).predict(
            rgb, name=evaluated.mono_name, depth=depth, instances=instances, view=view
        )
        ga = np.load(tmp_path / out / f"{image.stem}_ga_depth.npy")
        valid = (ga > 0.1 * 1.01) & (ga < 8.0 * 0.99)  # not clamped
        # GA is an affine map of the stand-in's output, so its inverse correlates perfectly with the right one.
        assert np.corrcoef(1.0 / ga[valid], mono[valid])[0, 1] > 1 - 1e-6
    assert not np.allclose(
        np.load(tmp_path / "found" / f"{image.stem}_ga_depth.npy"),
        np.load(tmp_path / "one" / f"{image.stem}_ga_depth.npy"),
    )


def test_infer_runs_temporal_ga_online_as_eval_does(tmp_path):
    # One call per frame, the filter carried in --ga-state: the GA scales equal eval's with the same temporal GA.

    seq = tmp_path / "data" / "seq"
    generate(
        GenerateConfig(
            preset="indoor", frames=4, width=64, height=64, quality="fast", seed=3, sparse=("uniform:60:gt",)
        ),
        seq,
        progress=False,
    )
    ckpt = checkpoint(tmp_path / "sml.ckpt")
    state = tmp_path / "ga_state.json"
    scales = []
    for i in range(4):
        gt = tmp_path / f"gt{i}.npy"
        np.save(gt, np.load(depth_path(seq, i)))
        sparse = seq / "sparse" / "uniform_60_gt" / "depth" / f"{i:06d}.png"
        out = tmp_path / f"infer{i}"
        args = ["--image", image_path(seq, i), "--sparse", sparse, "--gt-depth", gt, "--out", out]
        flags = ["--temporal-ga", "kalman:0.05", "--ga-state", state]
        assert visynth.cli.main(["infer", "--checkpoint", str(ckpt), *map(str, args), *map(str, flags)]) == 0
        summary = json.loads((out / f"{image_path(seq, i).stem}_result.json").read_text())
        assert summary["temporal_ga"]["mode"] == "kalman"
        scales.append(summary["ga"]["scale"])
    evaluated = tmp_path / "eval"
    argv = ["eval", "--checkpoint", str(ckpt), "--dataset", f"visynth:{tmp_path / 'data'}", "--sparse", "uniform_60_gt"]
    argv += ["--protocol", "void", "--temporal-ga", "kalman:0.05", "--figures", "0"]  # infer's ranges
    assert visynth.cli.main([*argv, "--quiet", "--out", str(evaluated)]) == 0
    rows = json.loads((evaluated / "results.json").read_text())["frames"]
    np.testing.assert_allclose(scales, [r["ga_scale"] for r in rows], rtol=1e-5)
    assert np.ptp(scales) > 0
    # temporal GA without a state file, or a state of another setting, is refused before any work
    base = ["infer", "--checkpoint", str(ckpt), "--image", str(image_path(seq, 0)), "--sparse", str(sparse)]
    base += ["--gt-depth", str(gt)]
    assert visynth.cli.main([*base, "--temporal-ga", "kalman", "--out", str(tmp_path / "x")]) == 2
    flags = ["--temporal-ga", "filter", "--ga-state", str(state)]
    assert visynth.cli.main([*base, *flags, "--out", str(tmp_path / "y")]) == 2
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_the_predictor_builds_the_scaffold_a_checkpoint_asks_for(tmp_path):
    """An untrained scale-base-scaffolding SML returns GA x the scaffolding its checkpoint's scaffold_reach and
    scaffold_neighbours name (training.inputs.sml_scaffold): the paper's map with (0, 1), the map reaching past the
    hull with a reach, and with robust knots a map interpolated again inside the hull."""
    from visynth.training.inputs import SmlPredictor, align_and_scaffold, sml_scaffold
    from visynth.training.scaffold import ScaffoldOptions

    rng = np.random.default_rng(4)
    height, width = 96, 128
    mono = (0.3 + rng.uniform(0, 1, (height, width))).astype(np.float32)
    depth = np.zeros((height, width), np.float32)
    rows, cols = rng.integers(20, 50, 30), rng.integers(30, 70, 30)  # a cluster: most pixels lie outside its hull
    depth[rows, cols] = rng.uniform(1.0, 4.0, 30)
    ranges = DepthRange(0.2, 50.0), DepthRange(0.1, 80.0)
    aligned = align_and_scaffold(mono, depth, depth > 0, *ranges)
    outside = aligned.scaffold == 1
    assert outside.mean() > 0.7
    got = {}
    for options in (ScaffoldOptions(0.0, 1), ScaffoldOptions(0.5, 1), ScaffoldOptions(0.0, 7)):
        model = ScaleMapLearner(
            scale_base="scaffolding",
            scaffold_reach=options.reach,
            scaffold_neighbours=options.neighbours,
            depth_range=(0.1, 80.0),
        )
        path = save_checkpoint(model, tmp_path / f"r{options.reach}n{options.neighbours}.ckpt")
        content = torch.load(path, weights_only=True)
        content["hyper_parameters"]["normalization"] = NORM
        torch.save(content, path)
        predictor = SmlPredictor(path)
        inverse, scales = predictor.predict(aligned, None)
        assert predictor.training_note().endswith(
            "scales multiply the scaffolding" + ("" if options.paper else f"; scaffolding: {options.describe()}")
        )
        want = sml_scaffold(aligned.scaffold, aligned.ga_inv, aligned.sparse_inv, aligned.sparse_valid, options)
        np.testing.assert_allclose(scales, want, rtol=1e-5)
        np.testing.assert_allclose(inverse, np.clip(aligned.ga_inv * want, 1 / 80.0, 10.0), rtol=1e-5)
        got[options.reach, options.neighbours] = scales
    assert np.array_equal(got[0.0, 1], aligned.scaffold)
    # past the hull the map now holds its nearest anchors' scales (the hull's own boundary pixels stay as they were)
    assert np.mean(got[0.5, 1][outside] != 1) > 0.98 and np.array_equal(got[0.5, 1][~outside], got[0.0, 1][~outside])
    # robust knots change the inside only (random anchors: most knots move to their neighbours' median)
    assert np.array_equal(got[0.0, 7][outside], got[0.0, 1][outside])
    assert np.mean(got[0.0, 7][~outside] != got[0.0, 1][~outside]) > 0.5
