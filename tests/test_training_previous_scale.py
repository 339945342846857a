"""The SML's previous_scale input (training.previous_scale): the previous frame's scale map warped into the
current frame on analytic scenes (pure translation, pure rotation, an occluder), the causal state along a
sequence, the input's channels, the checkpoint round trip, the training step's feeding of frame b, and
`visynth eval` / `visynth infer` refusing a setup that cannot feed it (exit status 2)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch
from helpers import H, K, W, pose

from visynth.base.errors import InputError
from visynth.training.previous_scale import IDENTITY, PreviousScale, sample, warp_scale
from visynth.training.sml import InputSpec, ScaleMapLearner, load_checkpoint, save_checkpoint, stack_inputs
from visynth.training.warp import bilinear

SPEC = InputSpec(("ga_depth", "scaffolding", "previous_scale"))
NORM = {"ga_mean": 0.4, "ga_std": 0.2, "scaffold_mean": 0.45, "scaffold_std": 0.25}


def plane_depth(T_world_cam, normal=(0.0, 0.0, 1.0), offset=4.0) -> np.ndarray:
    """Depth of the world plane n . X = offset seen from T_world_cam (every pixel)."""
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    d = rays @ T_world_cam[:3, :3].T
    n = np.asarray(normal, np.float64)
    return (offset - n @ T_world_cam[:3, 3]) / (d @ n)


def linear_map(alpha=0.01, beta=-0.004, gamma=0.8):
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    return lambda x, y: alpha * x + beta * y + gamma, (alpha * u + beta * v + gamma).astype(np.float32), u, v


def test_a_pure_translation_shifts_a_linear_map_by_f_t_over_z():
    # a fronto-parallel wall 4 m away; frame b is frame a moved 0.4 m along x: b's pixel u sees what a saw at
    # u + f t / Z = u + 4 px, so the warped map is the linear map shifted by 4 px, and 1 where that is outside a
    f, scale_a, u, v = linear_map()
    pose_a, pose_b = pose(), pose(translation=(0.4, 0.0, 0.0))
    out = warp_scale(scale_a, plane_depth(pose_b), plane_depth(pose_a), pose_b, pose_a, K)
    near, outside = u + 4.0 <= W - 2, u + 4.0 > W - 1  # (the column landing on a's last one is float rounding's)
    np.testing.assert_allclose(out[near], f(u + 4.0, v)[near], atol=1e-5)
    assert np.all(out[outside] == IDENTITY) and outside.sum() == 4 * H


@pytest.mark.parametrize("yaw", [3.0, -5.0])
def test_a_pure_rotation_moves_the_map_by_the_homography(yaw):
    # a pure rotation: b's pixel lands in a at K R_ab K^-1 [u v 1], whatever the depth (a tilted plane here)
    f, scale_a, u, v = linear_map()
    pose_a, pose_b = pose(), pose(rotation_deg=(0.0, yaw, 0.0))
    normal = (0.1, -0.2, 1.0)
    out = warp_scale(scale_a, plane_depth(pose_b, normal), plane_depth(pose_a, normal), pose_b, pose_a, K)
    R_ab = pose_a[:3, :3].T @ pose_b[:3, :3]
    rays = np.stack([u, v, np.ones_like(u)], -1) @ (K @ R_ab @ np.linalg.inv(K)).T
    ua, va = rays[..., 0] / rays[..., 2], rays[..., 1] / rays[..., 2]
    inside = (ua >= 0) & (ua <= W - 1) & (va >= 0) & (va <= H - 1)
    margin = (ua >= 0.01) & (ua <= W - 1.01) & (va >= 0.01) & (va <= H - 1.01)  # float rounding at the border
    np.testing.assert_allclose(out[margin], f(ua, va)[margin], atol=1e-4)
    assert np.all(out[~inside] == IDENTITY)
    assert 0.99 * H * W > inside.sum() > 0.8 * H * W  # the rotation moves a few columns out of view


def test_an_occluder_in_the_previous_frame_and_a_constant_map():
    # a constant map lands as itself where co-visible; where frame a saw an object in front (its depth far from
    # the carried one), the pixel is occluded and gets the identity
    pose_a = pose_b = pose()
    depth_a = plane_depth(pose_a)
    depth_a[10:20, 30:40] = 1.0  # a box 1 m away in a only (it has moved out of b)
    out = warp_scale(np.full((H, W), 1.3, np.float32), plane_depth(pose_b), depth_a, pose_b, pose_a, K)
    box = np.zeros((H, W), bool)
    box[9:21, 29:41] = True  # bilinear: the box's border pixels blend with the wall and fail as well
    assert np.all(out[10:20, 30:40] == IDENTITY)
    np.testing.assert_allclose(out[~box], 1.3, atol=1e-6)


def test_torch_sampling_agrees_with_the_warps_bilinear():
    rng = np.random.default_rng(0)
    values = rng.uniform(0.5, 2.0, (H, W)).astype(np.float32)
    u, v = rng.uniform(-2, W + 1, (H, W)), rng.uniform(-2, H + 1, (H, W))
    expected, valid = bilinear(values.astype(np.float64), u, v)
    got = sample(
        torch.from_numpy(values)[None, None],
        torch.tensor(u)[None],
        torch.tensor(v)[None],
        torch.from_numpy(valid)[None],
    )[0, 0].numpy()
    np.testing.assert_allclose(got[valid], expected[valid], atol=1e-5)
    assert np.all(got[~valid] == IDENTITY) and 0 < valid.mean() < 1


def test_the_state_is_causal_starts_each_sequence_at_the_identity_and_needs_vio_poses():
    f, scale_a, u, v = linear_map()
    pose_a, pose_b = pose(), pose(translation=(0.4, 0.0, 0.0))
    depth_a, depth_b = plane_depth(pose_a), plane_depth(pose_b)
    state = PreviousScale()
    first = state.channel("s", depth_a, pose_a, K)
    assert first.shape == (H, W) and np.all(first == IDENTITY)  # a sequence's first frame
    state.update("s", scale_a, depth_a, pose_a)
    second = state.channel("s", depth_b, pose_b, K)
    np.testing.assert_array_equal(second, warp_scale(scale_a, depth_b, depth_a, pose_b, pose_a, K))
    assert not np.all(second == IDENTITY)
    assert np.all(state.channel("s", depth_b, np.full((4, 4), np.nan), K) == IDENTITY)  # the VIO lost track
    assert np.all(state.channel("t", depth_b, pose_b, K) == IDENTITY)  # a new sequence
    state.update("t", scale_a, depth_a, np.full((4, 4), np.nan))  # a frame without a pose carries nothing
    assert np.all(state.channel("t", depth_b, pose_b, K) == IDENTITY)


def test_the_input_has_three_channels_with_the_option_and_two_without():
    ga, scaffold = np.full((H, W), 0.5, np.float32), np.zeros((H, W), np.float32)
    previous = np.full((H, W), 1.25, np.float32)
    assert stack_inputs(InputSpec(), ga, scaffold).shape == (2, H, W)
    x = stack_inputs(SPEC, ga, scaffold, previous_scale=previous)
    assert x.shape == (3, H, W) and SPEC.count == 3 and SPEC.offset("previous_scale") == 2
    np.testing.assert_allclose(x[2], 0.25)  # fed as scale - 1
    assert np.all(stack_inputs(SPEC, ga, scaffold)[2] == 0)  # no predecessor: the identity scale 1
    assert ScaleMapLearner.for_inputs(SPEC).first[0].weight.shape[1] == 3
    with pytest.raises(InputError, match="previous_scale"):
        stack_inputs(SPEC, ga, scaffold, previous_scale=previous[:, :10])


def checkpoint(path, inputs=SPEC):
    torch.manual_seed(0)
    save_checkpoint(ScaleMapLearner.for_inputs(inputs, depth_range=(0.1, 80.0)), path)
    content = torch.load(path, weights_only=True)
    content["hyper_parameters"]["normalization"] = NORM
    torch.save(content, path)
    return path


def test_a_checkpoint_round_trip_keeps_the_option(tmp_path):
    model = load_checkpoint(checkpoint(tmp_path / "prev.ckpt"))
    assert model.inputs == SPEC and model.inputs.previous_scale and model.in_channels == 3
    plain = load_checkpoint(checkpoint(tmp_path / "plain.ckpt", InputSpec()))
    assert not plain.inputs.previous_scale and plain.in_channels == 2


def test_the_training_step_feeds_b_the_detached_warped_scale_map_of_a():
    from visynth.training.trainer import ModelConfig, OptimConfig, SMLModule

    torch.manual_seed(0)
    module = SMLModule(ModelConfig(inputs=SPEC.channels), OptimConfig())
    h, w = 32, 64
    seen = []
    forward = module.model.forward

    def recording(x, ga_inv, scaffold=None):
        seen.append(x.detach().clone())
        out = forward(x, ga_inv, scaffold)
        seen.append(out[1].detach().clone())
        return out

    module.model.forward = recording

    def frame():
        return {
            "x": torch.randn(2, 3, h, w).index_fill_(1, torch.tensor([2]), 0.0),
            "ga_inv": torch.full((2, 1, h, w), 0.5),
            "scaffold": torch.ones(2, 1, h, w),  # the raw scaffolding every cached sample carries
            "target_inv": torch.full((2, 1, h, w), 0.4),
            "target_valid": torch.ones(2, 1, h, w, dtype=torch.bool),
        }

    rows, cols = torch.meshgrid(
        torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij"
    )
    valid = torch.ones(2, 1, h, w, dtype=torch.bool)
    valid[:, :, :, :8] = False  # these pixels of b see nothing of a
    batch = frame() | {
        "next": frame(),
        "back_u": (cols + 2.0).expand(2, 1, h, w),  # b's pixel lands 2 px to the right in a
        "back_v": rows.expand(2, 1, h, w),
        "back_valid": valid,
        "warp_u": cols.expand(2, 1, h, w),
        "warp_v": rows.expand(2, 1, h, w),
        "warp_ray_z": torch.ones(2, 1, h, w),
        "warp_t_z": torch.zeros(2),
        "warp_valid": torch.ones(2, 1, h, w, dtype=torch.bool),
    }
    module._losses(batch)
    assert len(seen) == 4  # a alone (no gradient), then a and b in one pass
    x_a, scales_a, x_b = seen[0], seen[1], seen[2][2:]
    assert torch.equal(x_a, batch["x"]) and torch.equal(seen[2][:2], batch["x"])  # a: the identity channel
    torch.testing.assert_close(x_b[:, :2], batch["next"]["x"][:, :2])
    expected = torch.where(valid, torch.nn.functional.pad(scales_a[..., 2:], (0, 2)), torch.ones(()))
    torch.testing.assert_close(x_b[:, 2:3, :, : w - 2], expected[..., : w - 2] - 1.0, atol=1e-5, rtol=0)
    assert torch.all(x_b[:, 2, :, :8] == 0)
    assert not torch.allclose(x_b[:, 2:3, :, 8:], torch.zeros(()))


# ------------------------------------------------------------------------------------------- eval and infer


@pytest.mark.slow  # renders a sequence and runs eval
def test_eval_feeds_the_channel_along_a_sequence_and_refuses_one_without_vio_poses(tmp_path, capsys):
    from tests.helpers import generated, run_in_process
    from visynth.sim.formats.tum import write_tum
    from visynth.sim.formats.void import write_depth_png
    from visynth.sim.sequence.reader import load_sequence

    seq = generated(tmp_path / "seq", frames=4, width=64, height=48, sparse=("uniform:50:gt",))
    ckpt = checkpoint(tmp_path / "prev.ckpt")
    args = ["eval", "--checkpoint", ckpt, "--dataset", f"visynth:{seq}", "--temporal", "--figures", "0"]
    refused = run_in_process(capsys, *args, "--out", tmp_path / "no_vio")
    assert refused.returncode == 2 and "previous_scale" in refused.stderr and "VIO" in refused.stderr
    assert "Traceback" not in refused.stderr and refused.stderr.count("\n") <= 2

    loaded = load_sequence(seq)
    write_tum(seq / "vio" / "uniform_50_gt" / "trajectory.tum", loaded.times, loaded.poses)
    done = run_in_process(capsys, *args, "--out", tmp_path / "eval")
    assert done.returncode == 0, done.stderr
    results = json.loads((tmp_path / "eval" / "results.json").read_text())
    assert results["config"]["sml"]["inputs"] == list(SPEC.channels)
    assert any("warped in causally" in note for note in results["notes"])

    # infer runs one image a call: it has no predecessor to warp, so it refuses the checkpoint
    image = sorted((seq / "image_left").glob("*.png"))[0]
    depth = np.asarray(loaded[0].depth, np.float32)
    write_depth_png(tmp_path / "sparse.png", np.where(np.arange(depth.size).reshape(depth.shape) % 7 == 0, depth, 0))
    np.save(tmp_path / "gt.npy", depth)
    assert cv2.imread(str(image)) is not None
    infer = run_in_process(
        capsys, "infer", "--checkpoint", ckpt, "--image", image, "--sparse", tmp_path / "sparse.png",
        "--gt-depth", tmp_path / "gt.npy", "--out", tmp_path / "infer",
    )  # fmt: skip
    assert infer.returncode == 2 and "previous_scale" in infer.stderr and "visynth infer" in infer.stderr


@pytest.mark.slow  # renders a sequence and trains the SML
def test_a_tiny_run_with_the_option_trains_on_pairs_and_records_it(tmp_path):
    import yaml

    from tests.helpers import generated
    from visynth.training.sml import read_checkpoint
    from visynth.training.trainer import load_config, run_training

    seq = generated(tmp_path / "seq", frames=4, width=64, height=48, sparse=("uniform:50:gt",))
    config = {
        "seed": 0,
        "data": {
            "train": {"kind": "visynth", "root": str(seq), "sparse": "uniform_50_gt"},
            "mono": {"name": "simulated", "options": {}},
            "cache_dir": str(tmp_path / "cache"),
            "train_size": [32, 64],
            "augment": True,
            "batch_size": 2,
            "num_workers": 0,
        },
        "model": {"inputs": list(SPEC.channels)},
        "optim": {"lr": 1.0e-3},
        "checkpoint": {"every_n_epochs": None, "every_n_train_steps": 4},
        "trainer": {"out_dir": str(tmp_path / "run"), "max_steps": 4, "max_epochs": -1, "accelerator": "cpu",
                    "devices": 1, "progress_bar": False, "num_sanity_val_steps": 0},
    }  # fmt: skip
    path = tmp_path / "prev.yaml"
    path.write_text(yaml.safe_dump(config))
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        result = run_training(load_config(path))
    finally:
        torch.set_num_threads(threads)
    assert result.global_step == 4
    hyper = read_checkpoint(result.checkpoints[0])["hyper_parameters"]
    assert hyper["sml"]["inputs"] == list(SPEC.channels) and hyper["sml"]["in_channels"] == 3
    # pairs although the temporal loss is off: frame a's scale map feeds b
    assert hyper["temporal"] == {
        "weight": 0.0,
        "pairs": 3,
        "previous_scale": {"warp": "ground truth depth and poses", "detached": True},
    }
    assert load_checkpoint(result.checkpoints[0]).inputs == SPEC
