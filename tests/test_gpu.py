"""The checks that need a CUDA GPU (skipped without one; CI has none): the tensor paths on the device equal the
numpy ones, the SML on the GPU matches the CPU, and a training run uses 16-bit mixed precision.

Only training/ is imported, so the test runs on a machine with torch, lightning, numba, scipy, timm, h5py and
OpenCV but without the simulator's dependencies: ``python -m pytest -q tests/test_gpu.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import yaml

from visynth.training import scaffold as sc
from visynth.training.align import global_align, global_align_torch
from visynth.training.sml import ScaleMapLearner, load_checkpoint

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")


def _frames(rng, batch, shape, n_points):
    ga = rng.uniform(0.2, 2.0, (batch, *shape)).astype(np.float32)
    valid = np.zeros((batch, *shape), bool)
    for b in range(batch):
        valid[b].flat[rng.choice(shape[0] * shape[1], n_points, replace=False)] = True
    sparse = np.where(valid, ga * rng.uniform(0.5, 2.0, ga.shape), 0.0).astype(np.float32)
    return ga, sparse, valid


@pytest.mark.parametrize("match_griddata_ties", [True, False])
def test_scaffold_torch_on_cuda_equals_the_numpy_path(match_griddata_ties):
    rng = np.random.default_rng(1)
    for n_points in (150, 1500):
        ga, sparse, valid = _frames(rng, 3, (480, 640), n_points)
        on_gpu = sc.scaffold_torch(
            *(torch.from_numpy(a).cuda() for a in (ga, sparse, valid)), match_griddata_ties=match_griddata_ties
        )
        assert on_gpu.scale_maps.device.type == "cuda" and not on_gpu.fallback.any()
        for b in range(3):
            expected = sc.scaffold(ga[b], sparse[b], valid[b], match_griddata_ties=match_griddata_ties)
            np.testing.assert_allclose(on_gpu.scale_maps[b].cpu().numpy(), expected, rtol=2e-6, atol=2e-6)


def test_global_alignment_on_cuda_equals_numpy():
    rng = np.random.default_rng(2)
    pred = rng.uniform(0.5, 3.0, (4, 96, 128)).astype(np.float32)
    mask = rng.random(pred.shape) < 0.02
    target = np.where(mask, 0.3 * pred + 0.1, 0.0).astype(np.float32)
    aligned, fit = global_align(pred, target, mask)
    aligned_gpu, fit_gpu = global_align_torch(*(torch.from_numpy(a).cuda() for a in (pred, target, mask)))
    np.testing.assert_allclose(torch.as_tensor(fit_gpu.scale).cpu().numpy(), fit.scale, rtol=1e-4)
    np.testing.assert_allclose(aligned_gpu.cpu().numpy(), aligned, rtol=1e-4, atol=1e-5)


def test_sml_on_cuda_matches_the_cpu_and_autocast_stays_close():
    torch.manual_seed(0)
    model = ScaleMapLearner().eval()
    x, ga = torch.rand(2, 2, 288, 384), torch.rand(2, 1, 288, 384) + 0.2
    with torch.inference_mode():
        depth_cpu, scales_cpu = model(x, ga)
        model = model.cuda()
        depth_gpu, scales_gpu = model(x.cuda(), ga.cuda())
        with torch.autocast("cuda", dtype=torch.float16):
            depth_half, _ = model(x.cuda(), ga.cuda())
    torch.testing.assert_close(scales_gpu.cpu(), scales_cpu, rtol=1e-3, atol=1e-3)
    torch.testing.assert_close(depth_gpu.cpu(), depth_cpu, rtol=1e-3, atol=1e-3)
    assert torch.isfinite(depth_half).all()
    relative = (depth_half.float() - depth_gpu).abs() / depth_gpu.abs().clamp_min(1e-3)
    assert relative.median() < 2e-3 and relative.max() < 5e-2, (float(relative.median()), float(relative.max()))


def test_training_on_a_gpu_uses_16_bit_mixed_precision_and_saves_a_checkpoint(tmp_path):
    from test_training_datasets import write_void_release

    # Imported here: the trainer brings Lightning (about 3 s of CPU), which every xdist worker would otherwise pay at
    # collection for a file that is skipped without a GPU.
    from visynth.training.trainer import build_trainer, load_config, run_training

    write_void_release(tmp_path / "void")
    config = {
        "seed": 0,
        "data": {
            "train": {"kind": "void", "root": str(tmp_path / "void"), "density": 150, "split": "train"},
            "mono": {"name": "simulated"},
            "cache_dir": str(tmp_path / "cache"),
            "train_size": [32, 32],
            "augment": False,
            "batch_size": 2,
            "num_workers": 0,
        },
        "model": {"depth_range": [0.1, 8.0]},
        "checkpoint": {"every_n_epochs": None, "every_n_train_steps": 6},
        "trainer": {
            "out_dir": str(tmp_path / "run"),
            "max_steps": 6,
            "max_epochs": -1,
            "accelerator": "gpu",
            "devices": 1,
            "log_every_n_steps": 1,
            "progress_bar": False,
            "num_sanity_val_steps": 0,
        },
    }
    path = tmp_path / "gpu.yaml"
    path.write_text(yaml.safe_dump(config))
    loaded = load_config(path)
    assert build_trainer(loaded).precision == "16-mixed"  # precision: auto on a GPU
    result = run_training(loaded)
    assert result.global_step == 6 and len(result.checkpoints) == 1
    model = load_checkpoint(result.checkpoints[0])
    assert all(math.isfinite(float(p.float().abs().sum())) for p in model.parameters())
