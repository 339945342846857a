"""The SML's temporal-consistency loss (training.losses.temporal_consistency) on the ground-truth warp of
training.warp, analytic planes ray-cast from posed pinhole cameras; the cache's frame pairs
(training.cache.CachedPairs); and a tiny `visynth train` run with optim.temporal_weight > 0."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import yaml
from helpers import H, K, W, pose

from visynth.base.errors import InputError
from visynth.training.cache import CachedPairs, sequence_pairs
from visynth.training.losses import temporal_consistency
from visynth.training.warp import dense_warp


def plane_depth(T_world_cam: np.ndarray, normal, offset: float) -> np.ndarray:
    """Planar depth of the world plane n . X = offset (0 where the ray misses it)."""
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    d = rays @ T_world_cam[:3, :3].T
    n = np.asarray(normal, np.float64)
    lam = (offset - n @ T_world_cam[:3, 3]) / (d @ n)
    return np.where(lam > 0, lam, 0.0)  # the ray has z = 1 in the camera, so lambda is the planar depth


def loss_of(depth_a, depth_b, warp, requires_grad=False):
    def inv(d):
        t = torch.tensor(np.where(d > 0, 1.0 / np.where(d > 0, d, 1.0), 0.0)[None, None], dtype=torch.float32)
        return t.requires_grad_(requires_grad)

    pred_a, pred_b = inv(depth_a), inv(depth_b)
    maps = [torch.from_numpy(np.ascontiguousarray(m))[None] for m in (warp.u, warp.v, warp.ray_z, warp.valid)]
    loss = temporal_consistency(pred_a, pred_b, *maps[:3], torch.tensor([warp.t_z]), maps[3])
    return loss, pred_a, pred_b


TILTED = ((0.2, -0.1, 1.0), 4.0)  # a tilted wall: its inverse depth is affine in the pixel, so bilinear is exact


def test_a_consistent_prediction_scores_zero_and_jitter_does_not():
    pa, pb = pose(), pose((1.0, 2.0, 0.5), (0.1, -0.03, 0.05))
    ga, gb = plane_depth(pa, *TILTED), plane_depth(pb, *TILTED)
    warp = dense_warp(ga, gb, pa, pb, K)
    assert warp.valid.sum() > 0.8 * H * W
    loss, _, _ = loss_of(ga, gb, warp)
    assert float(loss) < 1e-5  # float32 rounding only
    jittered, _, _ = loss_of(ga, 1.1 * gb, warp)
    assert float(jittered) == pytest.approx(math.log(1.1), rel=1e-3)


@pytest.mark.parametrize("s_a, s_b", [(1.0, 1.05), (1.0, 1.2), (1.3, 0.8)])
def test_a_per_frame_scale_jitter_under_rotation_gives_the_log_ratio(s_a, s_b):
    # About the camera centre the carried depth scales with the prediction's, so the term is |log s_a - log s_b|.
    pa, pb = pose(), pose((0.5, 3.0, 0.0))
    ga, gb = plane_depth(pa, *TILTED), plane_depth(pb, *TILTED)
    warp = dense_warp(ga, gb, pa, pb, K)
    loss, _, _ = loss_of(s_a * ga, s_b * gb, warp)
    assert float(loss) == pytest.approx(abs(math.log(s_a / s_b)), rel=1e-3, abs=1e-5)


def test_a_scale_jitter_moving_forward_matches_the_closed_form():
    # A wall at Z, the camera steps c toward it: a's depth s_a Z carried into b is s_a Z - c, b predicts s_b (Z - c).
    Z, c, s_a, s_b = 5.0, 0.4, 1.1, 0.95
    pa, pb = pose(), pose(translation=(0.0, 0.0, c))
    ga, gb = plane_depth(pa, (0, 0, 1), Z), plane_depth(pb, (0, 0, 1), Z)
    warp = dense_warp(ga, gb, pa, pb, K)
    assert warp.t_z == pytest.approx(-c)
    loss, _, _ = loss_of(s_a * ga, s_b * gb, warp)
    assert float(loss) == pytest.approx(abs(math.log(s_b * (Z - c)) - math.log(s_a * Z - c)), rel=1e-4)


def test_the_gradient_reaches_both_frames_and_pulls_them_together():
    pa, pb = pose(), pose((0.5, 2.0, 0.0), (0.05, 0.0, 0.1))
    ga, gb = plane_depth(pa, *TILTED), plane_depth(pb, *TILTED)
    warp = dense_warp(ga, gb, pa, pb, K)
    loss, pred_a, pred_b = loss_of(ga, 1.2 * gb, warp, requires_grad=True)
    loss.backward()
    for grad in (pred_a.grad, pred_b.grad):
        assert torch.isfinite(grad).all() and grad.abs().sum() > 0
    # b is predicted too far (inverse depth too small): descending raises b's inverse depth and lowers a's
    valid_b = pred_b.grad[0, 0] != 0
    assert (pred_b.grad[0, 0][valid_b] < 0).mean(dtype=torch.float32) > 0.99
    assert (pred_a.grad[0, 0][torch.from_numpy(warp.valid)] > 0).all()


def test_a_flipped_pair_with_the_flipped_warp_scores_the_same():
    pa, pb = pose(), pose((1.0, -2.0, 0.0), (-0.1, 0.02, 0.05))
    ga, gb = plane_depth(pa, *TILTED), plane_depth(pb, *TILTED)
    warp = dense_warp(ga, gb, pa, pb, K)
    plain, _, _ = loss_of(ga, 1.15 * gb, warp)
    flipped, _, _ = loss_of(ga[:, ::-1], 1.15 * gb[:, ::-1], warp.flipped())
    assert float(flipped) == pytest.approx(float(plain), rel=1e-4)
    consistent, _, _ = loss_of(ga[:, ::-1], gb[:, ::-1], warp.flipped())
    assert float(consistent) < 1e-5


def test_no_correspondence_gives_a_zero_that_backpropagates():
    pred = torch.ones(2, 1, 8, 8, requires_grad=True)
    zeros = torch.zeros(2, 8, 8)
    loss = temporal_consistency(pred, pred * 2, zeros, zeros, zeros + 1, torch.zeros(2), zeros.bool())
    loss.backward()
    assert float(loss.detach()) == 0.0 and pred.grad is not None
    with pytest.raises(InputError):
        temporal_consistency(pred, pred[:1], zeros, zeros, zeros, torch.zeros(2), zeros.bool())


def test_pairs_stay_inside_one_sequence_and_need_poses():
    names = ["s0/000000", "s0/000003", "s1/000000", "s1/000001", "s1/000002", "tum_frame"]
    poses = np.stack([np.eye(4)] * 6)
    poses[4] = np.nan
    assert sequence_pairs(names, poses) == [0, 2]


# ------------------------------------------------------------------------------------------- with the cache


@pytest.fixture(scope="module")
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    from tests.helpers import generated

    return generated(tmp_path_factory.mktemp("seq") / "seq", frames=4, width=64, height=48, sparse=("uniform:50:gt",))


def tiny(sequence, work, **optim) -> dict:
    return {
        "seed": 0,
        "data": {
            "train": {"kind": "visynth", "root": str(sequence), "sparse": "uniform_50_gt"},
            "mono": {"name": "simulated", "options": {}},
            "cache_dir": str(work / "cache"),
            "train_size": [32, 64],
            "augment": True,
            "batch_size": 2,
            "num_workers": 0,
        },
        "optim": {"lr": 1.0e-3, **optim},
        "checkpoint": {"every_n_epochs": None, "every_n_train_steps": 6},
        "trainer": {
            "out_dir": str(work / "run"),
            "max_steps": 6,
            "max_epochs": -1,
            "accelerator": "cpu",
            "devices": 1,
            "log_every_n_steps": 1,
            "progress_bar": False,
            "num_sanity_val_steps": 0,
        },
    }


def test_cached_pairs_carry_a_warp_the_ground_truth_satisfies(sequence, tmp_path, one_thread):
    from visynth.training.cache import precompute
    from visynth.training.sml import InputSpec
    from visynth.training.trainer import TrainConfig

    config = TrainConfig.from_mapping(tiny(sequence, tmp_path), "test")
    report = precompute(config.precompute_spec(), config.data.cache_dir, progress=False)
    torch.manual_seed(0)
    pairs = CachedPairs(report.path, "train", InputSpec(("ga_depth", "scaffolding")), (32, 48), augment=True)
    assert len(pairs) == 3  # 4 frames of one sequence
    for k in range(12):  # random crops and flips: the warp must follow the window
        item = pairs[k % 3]
        a, b = item, item["next"]
        assert a["x"].shape == b["x"].shape == (2, 32, 48)
        assert b["index"] == a["index"] + 1
        valid = item["warp_valid"]
        assert valid.sum() > 0.3 * valid.numel()
        warp = [item[f"warp_{n}"] for n in ("u", "v", "ray_z")] + [item["warp_t_z"][None], valid]
        gt_loss = temporal_consistency(a["target_inv"][None], b["target_inv"][None], *warp)
        jitter = temporal_consistency(a["target_inv"][None], 1.1 * b["target_inv"][None], *warp)
        assert float(gt_loss) < 0.01  # bilinear at the rendered scene's edges only
        assert float(jitter) == pytest.approx(math.log(1.1), abs=0.01)


@pytest.mark.slow  # trains the SML
def test_a_tiny_run_with_the_temporal_loss_trains_and_records_its_weight(sequence, tmp_path, one_thread):
    import csv

    from visynth.training.sml import read_checkpoint
    from visynth.training.trainer import load_config, run_training

    path = tmp_path / "temporal.yaml"
    path.write_text(yaml.safe_dump(tiny(sequence, tmp_path, temporal_weight=0.5)))
    result = run_training(load_config(path))
    assert result.global_step == 6 and len(result.checkpoints) == 1
    hyper = read_checkpoint(result.checkpoints[0])["hyper_parameters"]
    assert hyper["optim"]["temporal_weight"] == 0.5
    assert hyper["temporal"] == {"weight": 0.5, "pairs": 3, "previous_scale": None}
    with open(result.log_dir / "metrics.csv") as f:
        temporal = [float(r["train/temporal_step"]) for r in csv.DictReader(f) if r.get("train/temporal_step")]
    assert len(temporal) == 6 and all(math.isfinite(t) and t > 0 for t in temporal)


def test_the_weight_is_checked(sequence, tmp_path):
    from visynth.training.mono.config import MonoTrainConfig
    from visynth.training.trainer import TrainConfig

    for bad in (-0.1, "x"):
        with pytest.raises(InputError, match="optim.temporal_weight"):
            TrainConfig.from_mapping(tiny(sequence, tmp_path, temporal_weight=bad), "test")
    assert TrainConfig.from_mapping(tiny(sequence, tmp_path), "test").optim.temporal_weight == 0.0
    with pytest.raises(InputError, match="temporal_weight"):
        MonoTrainConfig.from_mapping(
            {"data": {"sources": [{"kind": "visynth", "root": str(sequence)}]}, "optim": {"temporal_weight": 0.1}}, "m"
        )
