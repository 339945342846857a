"""Monocular training: MidasNet_small's official layout, the MiDaS loss, train-mono end to end, eval-mono."""

from __future__ import annotations

import functools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import timm
import torch
import yaml
from helpers import run_in_process

from visynth.base.errors import InputError
from visynth.eval.mono import MonoEvalConfig, run_mono_eval
from visynth.sim.dataset.config import load_config
from visynth.training import sml
from visynth.training.align import DepthRange
from visynth.training.losses import fit_scale_shift_batch, gradient_matching, ssi_loss
from visynth.training.mono.checkpoint import load_midas_small, load_visynth_mono, read_baseline, save_midas_small
from visynth.training.mono.config import AugmentConfig, MonoDataConfig, load_mono_config
from visynth.training.mono.datamodule import MonoDataModule
from visynth.training.mono.dataset import MonoFrames
from visynth.training.mono.metrics import aligned_absrel
from visynth.training.mono.midas_small import MidasSmallEstimator
from visynth.training.mono.module import MonoModule
from visynth.training.mono.network import MidasNetConfig, MidasSmall, midas_small_network
from visynth.training.mono.spec import make_estimator

ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------------------------------------
# Layout: the published MidasNet_small (isl-org/MiDaS midas_net_custom.py + blocks.py), written out as a spec


def reference_layout() -> dict[str, tuple[int, ...]]:
    """Key -> shape of MidasNet_small(features=64, backbone=efficientnet_lite3, expand=True, non_negative=True),
    from the published definitions: `_make_efficientnet_backbone` groups the backbone as layer1 = (conv_stem,
    bn1, act1, blocks[0], blocks[1]), layer2 = blocks[2], layer3 = blocks[3:5], layer4 = blocks[5:9]; the
    conv_head / bn2 / classifier are not used. `_make_scratch([32, 48, 136, 384], 64, expand=True)` makes
    bias-free 3x3 convs to 64 / 128 / 256 / 512. `FeatureFusionBlock_custom(f, expand)` holds two residual units
    (two biased 3x3 f -> f convs each, no BN) and a biased 1x1 out_conv f -> f/2 (f -> f for refinenet1, built
    without expand). `output_conv`: [0] 3x3 64 -> 32, [1] Interpolate, [2] 3x3 32 -> 32, [3] ReLU, [4] 1x1 32 -> 1,
    [5] ReLU, [6] Identity."""
    layout = {}
    effnet = timm.create_model("tf_efficientnet_lite3", pretrained=False)  # the backbone, without act1 (no weights)
    where = {
        "conv_stem": "layer1.0",
        "bn1": "layer1.1",
        "blocks.0": "layer1.3",
        "blocks.1": "layer1.4",
        "blocks.2": "layer2.0",
        "blocks.3": "layer3.0",
        "blocks.4": "layer3.1",
        "blocks.5": "layer4.0",
        "blocks.6": "layer4.1",
    }
    for key, value in effnet.state_dict().items():
        for prefix, target in where.items():
            if key.startswith(prefix + "."):
                layout[f"pretrained.{target}.{key[len(prefix) + 1 :]}"] = tuple(value.shape)
    for n, (cin, cout) in enumerate(zip((32, 48, 136, 384), (64, 128, 256, 512)), start=1):
        layout[f"scratch.layer{n}_rn.weight"] = (cout, cin, 3, 3)
    for n, (f, out) in {4: (512, 256), 3: (256, 128), 2: (128, 64), 1: (64, 64)}.items():
        for unit in ("resConfUnit1", "resConfUnit2"):
            for conv in ("conv1", "conv2"):
                layout[f"scratch.refinenet{n}.{unit}.{conv}.weight"] = (f, f, 3, 3)
                layout[f"scratch.refinenet{n}.{unit}.{conv}.bias"] = (f,)
        layout[f"scratch.refinenet{n}.out_conv.weight"] = (out, f, 1, 1)
        layout[f"scratch.refinenet{n}.out_conv.bias"] = (out,)
    for index, shape in {0: (32, 64, 3, 3), 2: (32, 32, 3, 3), 4: (1, 32, 1, 1)}.items():
        layout[f"scratch.output_conv.{index}.weight"] = shape
        layout[f"scratch.output_conv.{index}.bias"] = shape[:1]
    return layout


@pytest.fixture(scope="module")
def official():
    torch.manual_seed(0)
    return MidasSmall().eval()


def test_default_network_has_exactly_the_published_midas_small_layout(official):
    ours = {k: tuple(v.shape) for k, v in official.state_dict().items()}
    reference = reference_layout()
    assert set(ours) == set(reference), (sorted(set(ours) ^ set(reference)))[:10]
    assert ours == reference
    assert isinstance(official.scratch.output_conv[5], torch.nn.ReLU)


def test_train_mono_checkpoint_and_exported_file_load_strictly_as_midas_small(official, tmp_path):
    state = {sml.CHECKPOINT_PREFIX + k: v for k, v in official.state_dict().items()}
    ckpt = tmp_path / "m.ckpt"
    torch.save(
        {"state_dict": state, "hyper_parameters": {"mono": {"network": {"encoder": sml.ENCODER_NAME, "features": 64}}}},
        ckpt,
    )
    x = torch.randn(1, 3, 64, 96)
    with torch.no_grad():
        expected = official(x)
        for loaded in (
            load_midas_small(ckpt),
            load_visynth_mono(ckpt)[0],
            load_midas_small(save_midas_small(official, tmp_path / "m.pt")),
        ):
            assert torch.equal(loaded(x), expected)
    # Provenance: the released weights stand for the paper's MiDaS-small; a network trained here does not.
    plain = MidasSmallEstimator(save_midas_small(official, tmp_path / "plain.pt"))
    assert plain.paper_model == "MiDaS-small" and "trained by" not in plain.label
    marked = save_midas_small(official, tmp_path / "marked.pt", trained_by={"command": "visynth train-mono"})
    raw = torch.load(marked, weights_only=True)
    parameters = raw["model"] if "optimizer" in raw else raw  # what MiDaS's own loader (BaseModel.load) does
    midas_small_network().load_state_dict(parameters, strict=True)
    for path in (marked, ckpt):
        estimator = MidasSmallEstimator(path)
        assert estimator.paper_model is None and "trained by visynth train-mono" in estimator.label
        assert torch.equal(estimator.network(x), expected)
    foreign = dict(state, **{"model.scratch.extra.weight": torch.zeros(1)})
    torch.save({"state_dict": foreign}, tmp_path / "bad.ckpt")
    with pytest.raises(InputError, match="1 foreign key.*scratch.extra.weight"):
        load_midas_small(tmp_path / "bad.ckpt")
    with pytest.raises(InputError, match="not a `visynth train-mono` checkpoint"):
        load_visynth_mono(tmp_path / "bad.ckpt")


def test_small_encoders_feed_the_same_decoder_at_strides_4_to_32():
    network = MidasSmall(MidasNetConfig("mobilenetv3_small_100", 16)).eval()
    assert network.pretrained.channels == (16, 24, 48, 576)
    assert network.scratch.layer4_rn.weight.shape == (128, 576, 3, 3)
    with torch.no_grad():
        assert network(torch.randn(2, 3, 64, 96)).shape == (2, 64, 96)
    with pytest.raises(InputError, match="not a timm model"):
        MidasSmall(MidasNetConfig("no_such_net", 16))
    with pytest.raises(InputError, match="even integer"):
        MidasNetConfig(features=7)


# --------------------------------------------------------------------------------------------------------
# Loss


def _maps(seed=0, shape=(3, 24, 32)):
    g = torch.Generator().manual_seed(seed)
    target = 0.2 + torch.rand(shape, generator=g)
    mask = torch.rand(shape, generator=g) > 0.2
    return target, mask


def test_scale_shift_fit_matches_numpy_least_squares():
    target, mask = _maps()
    pred = torch.randn(target.shape, generator=torch.Generator().manual_seed(1))
    scale, shift = fit_scale_shift_batch(pred.double(), target.double(), mask)
    for i in range(3):
        a = np.stack([pred[i][mask[i]].numpy(), np.ones(int(mask[i].sum()))], 1)
        s, t = np.linalg.lstsq(a, target[i][mask[i]].numpy(), rcond=None)[0]
        assert scale[i].item() == pytest.approx(s, rel=1e-6) and shift[i].item() == pytest.approx(t, rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("alignment", ["ls", "trimmed"])
def test_ssi_loss_ignores_scale_and_shift_and_invalid_pixels(alignment):
    target, mask = _maps()
    target = target.double()
    scales = torch.tensor([2.0, 0.5, 7.0], dtype=torch.float64)[:, None, None]
    shifts = torch.tensor([0.3, -1.0, 4.0], dtype=torch.float64)[:, None, None]
    exact = ssi_loss(scales * target + shifts, target, mask, alignment)
    assert exact.total.item() < 1e-9
    pred = target + 0.1 * torch.randn(target.shape, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    base = ssi_loss(pred, target, mask, alignment)
    moved = ssi_loss(scales * pred + shifts, target, mask, alignment)
    assert base.total.item() > 1e-4
    assert moved.total.item() == pytest.approx(base.total.item(), rel=1e-4)
    garbage = torch.where(mask, pred, torch.full_like(pred, 1e6))
    assert ssi_loss(garbage, torch.where(mask, target, torch.inf), mask, alignment).total.item() == pytest.approx(
        base.total.item(), rel=1e-5
    )


def test_trimmed_loss_is_the_mean_of_the_smallest_80_percent_of_normalised_residuals():
    target, mask = _maps(shape=(2, 20, 20))
    pred = 3.0 * target + 1.0 + 0.05 * torch.randn(target.shape, generator=torch.Generator().manual_seed(4))
    pred[0, :4] += 5.0  # outliers: the largest residuals, which the trimmed loss drops
    total, count = 0.0, 0
    for i in range(2):
        p, t = pred[i][mask[i]].double().numpy(), target[i][mask[i]].double().numpy()
        p_hat = (p - np.median(p)) / np.mean(np.abs(p - np.median(p)))
        t_hat = (t - np.median(t)) / np.mean(np.abs(t - np.median(t)))
        residuals = np.sort(np.abs(p_hat - t_hat))
        total += residuals[: int(len(residuals) * 0.8)].sum()
        count += len(residuals)
    trimmed = ssi_loss(pred, target, mask, "trimmed", gradient_weight=0)
    assert trimmed.depth.item() == pytest.approx(total / (2 * count), rel=1e-4)
    untrimmed = ssi_loss(pred, target, mask, "trimmed", gradient_weight=0, trim=0.0)
    assert untrimmed.depth.item() > 1.5 * trimmed.depth.item()


def test_gradient_term_sums_four_scales_of_the_aligned_residual():
    target, mask = _maps(shape=(2, 32, 32))
    pred = target + 0.05 * torch.randn(target.shape, generator=torch.Generator().manual_seed(3))
    terms = ssi_loss(pred, target, mask, "ls")
    scale, shift = fit_scale_shift_batch(pred, target, mask)
    aligned = scale[:, None, None] * pred + shift[:, None, None]
    assert terms.gradient.item() == pytest.approx(4 * gradient_matching(aligned, target, mask, 4).item(), rel=1e-6)
    assert terms.total.item() == pytest.approx(terms.depth.item() + 0.5 * terms.gradient.item(), rel=1e-6)


# --------------------------------------------------------------------------------------------------------
# train-mono and eval-mono end to end (a TartanAir-layout folder: depth-only frames, no sparse depth)


def write_tartanair(root: Path, n: int, seed: int, depth_scale: float = 1.0, height: int = 48) -> Path:
    """Frames whose image encodes depth (brightness falls with depth), so a network can learn it."""
    import cv2

    rng = np.random.default_rng(seed)
    seq = root / "office" / "Easy" / "P000"
    (seq / "image_left").mkdir(parents=True)
    (seq / "depth_left").mkdir(parents=True)
    for i in range(n):
        rows = np.linspace(0, 1, height)[:, None] * np.ones((1, 64))
        depth = (1.0 + 3.0 * (rows if i % 2 else 1 - rows) + 0.2 * rng.random((height, 64))).astype(np.float32)
        gray = np.clip(255 / depth, 0, 255).astype(np.uint8)
        cv2.imwrite(str(seq / "image_left" / f"{i:06d}_left.png"), np.dstack([gray] * 3))
        np.save(seq / "depth_left" / f"{i:06d}_left_depth.npy", depth * depth_scale)
    np.savetxt(seq / "pose_left.txt", np.tile([0, 0, 0, 0, 0, 0, 1.0], (n, 1)))
    return root


def run_visynth(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "visynth", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        env={"PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1"},
    )


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mono")
    train, val = write_tartanair(tmp / "train", 6, 0), write_tartanair(tmp / "val", 2, 1)
    config = {
        "seed": 0,
        "data": {
            "sources": [
                {"kind": "tartanair", "root": str(train)},
                {"kind": "tartanair", "root": str(val), "weight": 0.5},
            ],
            "val": {"kind": "tartanair", "root": str(val)},
            "cache_dir": str(tmp / "cache"),
            "train_size": [32, 64],
            "batch_size": 2,
            "num_workers": 0,
        },
        "model": {"encoder": "mobilenetv3_small_100", "features": 16},
        "trainer": {
            "out_dir": str(tmp / "run"),
            "max_epochs": 1,
            "max_steps": 2,
            "num_sanity_val_steps": 0,
            "progress_bar": False,
            "accelerator": "cpu",
        },
        "checkpoint": {"save_last": True},
    }
    (tmp / "mono.yaml").write_text(yaml.safe_dump(config))
    result = run_visynth("train-mono", "--config", str(tmp / "mono.yaml"), cwd=tmp)
    assert result.returncode == 0, result.stderr[-3000:]
    return tmp, result


def test_train_mono_writes_a_checkpoint_that_carries_its_network_and_baseline(trained):
    tmp, result = trained
    last = tmp / "run" / "checkpoints" / "last.ckpt"
    assert f"--mono visynth:{last}" in result.stdout
    network, saved = load_visynth_mono(last)
    assert saved["network"] == {"encoder": "mobilenetv3_small_100", "features": 16} and saved["input_bound"] == 64

    baseline = read_baseline(last)
    assert baseline.shape == (32, 64) and np.all(np.isfinite(baseline))
    # Half the targets are the other half upside down (mirrored ramps), so their mean is symmetric top to bottom.
    rows = baseline.mean(axis=1)
    np.testing.assert_allclose(rows, rows[::-1], rtol=0.05)
    assert np.ptp(rows) > 0.1 * rows.mean()  # and not flat: it is a mean of the targets, not a constant
    estimator = make_estimator("visynth", weights=last)
    assert estimator.predict(np.zeros((48, 64, 3), np.uint8)).shape == (48, 64)
    assert not (tmp / "run" / "midas_small.pt").exists()  # only the official architecture is exported


def test_in_memory_frames_equal_the_frames_read_from_the_cache_file(trained):
    tmp, _ = trained
    caches = sorted((tmp / "cache").glob("mono-cache-*.h5"))
    assert caches
    on_disk = MonoFrames(caches, (32, 64), AugmentConfig(), seed=3)
    in_memory = MonoFrames(caches, (32, 64), AugmentConfig(), seed=3, in_memory=True)
    assert len(on_disk) == len(in_memory) > 0
    for index in range(len(on_disk)):
        a, b = on_disk[index], in_memory[index]
        for key in ("x", "target_inv", "target_valid"):
            assert torch.equal(a[key], b[key]), (index, key)
    assert not torch.equal(on_disk[0]["x"], on_disk[1]["x"])  # the frames differ, so equality says something
    with pytest.raises(InputError, match="data.in_memory: expected true or false"):
        MonoDataConfig.from_mapping({"sources": [{"kind": "tartanair", "root": str(tmp)}], "in_memory": "yes"}, "x")


def test_each_epoch_draws_new_augmentations(trained):
    from types import SimpleNamespace

    tmp, _ = trained
    frames = MonoFrames(sorted((tmp / "cache").glob("mono-cache-*.h5")), (32, 64), AugmentConfig(), seed=0)
    first = frames[0]["x"]
    module = MonoModule(load_mono_config(tmp / "mono.yaml"))
    module._trainer = SimpleNamespace(current_epoch=3, datamodule=SimpleNamespace(train_set=frames))
    module.on_train_epoch_start()
    assert frames.epoch == 3 and not torch.equal(frames[0]["x"], first)
    frames.epoch = 0
    assert torch.equal(frames[0]["x"], first)  # seeded: epoch and index fix the draw


def test_train_mono_resumes_and_refuses_a_foreign_checkpoint(trained, capsys, monkeypatch):
    tmp, _ = trained
    monkeypatch.chdir(tmp)
    last = tmp / "run" / "checkpoints" / "last.ckpt"
    config = yaml.safe_load((tmp / "mono.yaml").read_text())
    config["trainer"].update(max_steps=3, max_epochs=5)
    (tmp / "resume.yaml").write_text(yaml.safe_dump(config))
    result = run_in_process(capsys, "train-mono", "--config", tmp / "resume.yaml", "--resume", last)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "step 3" in result.stdout
    config["model"]["features"] = 32
    (tmp / "other.yaml").write_text(yaml.safe_dump(config))
    result = run_in_process(capsys, "train-mono", "--config", tmp / "other.yaml", "--resume", last)
    assert result.returncode == 2 and "the config asks for" in result.stderr and "Traceback" not in result.stderr


def test_eval_mono_reports_network_and_baseline_rows_and_a_figure(trained, capsys):
    tmp, _ = trained
    last = tmp / "run" / "checkpoints" / "last.ckpt"
    result = run_in_process(
        capsys,
        "eval-mono",
        "--checkpoint",
        str(last),
        "--dataset",
        f"tartanair:{tmp / 'val'}",
        "--figures",
        "1",
        "--quiet",
        "--out",
        str(tmp / "eval"),
    )
    assert result.returncode == 0, result.stderr[-3000:]
    payload = json.loads((tmp / "eval" / "results.json").read_text())
    rows = {row["method"]: row for row in payload["rows"]}
    assert len(rows) == 2 and all(row["frames"] == 2 for row in rows.values())
    baseline = rows["trivial baseline: training mean inverse-depth image"]
    assert 0 < baseline["absrel"] < 1 and baseline["delta_error_pct"] == pytest.approx(100 * (1 - baseline["delta1"]))
    assert (tmp / "eval" / "figures" / "mono.png").stat().st_size > 1000


def test_aligned_absrel_recovers_an_affine_prediction_exactly_and_refuses_a_flat_one():
    depth = torch.linspace(1.0, 4.0, 48 * 64, dtype=torch.float64).reshape(1, 48, 64)
    valid = torch.ones(depth.shape, dtype=torch.bool)
    affine = 3.0 / depth + 0.7  # relative inverse depth: any positive scale and shift of the truth
    absrel, fitted, aligned = aligned_absrel(affine, 1.0 / depth, valid, DepthRange(0.1, 80.0))
    assert bool(fitted[0]) and float(absrel[0]) < 1e-12
    torch.testing.assert_close(aligned, depth, rtol=1e-9, atol=0)
    clamped, _, _ = aligned_absrel(affine, 1.0 / depth, valid, DepthRange(2.0, 80.0))  # predictions >= 2 m
    near = depth[depth < 2.0]
    assert float(clamped[0]) == pytest.approx(float(((2.0 - near) / near).sum()) / depth.numel(), rel=1e-9)
    _, fitted, _ = aligned_absrel(torch.ones_like(depth), 1.0 / depth, valid, DepthRange(0.1, 80.0))
    assert not bool(fitted[0])  # a flat prediction has no least-squares scale


def test_train_mono_validation_and_eval_mono_give_the_same_absrel_on_the_same_frames(trained, tmp_path):
    """The validation step's per-image AbsRel and eval-mono's, for the same network on the same frames (the crop
    is the whole 64 x 64 frame, the network runs at that size in both, and the frames' depths lie inside both
    valid ranges), are one number: both score through training.mono.metrics."""
    tmp, _ = trained
    last = tmp / "run" / "checkpoints" / "last.ckpt"  # trained at input bound 64: eval-mono runs it at 64 x 64
    frames = write_tartanair(tmp_path / "square", 3, 2, height=64)
    config = yaml.safe_load((tmp / "mono.yaml").read_text())
    config["data"].update(train_size=[64, 64], cache_dir=str(tmp_path / "cache"))
    config["data"]["val"] = {"kind": "tartanair", "root": str(frames)}
    config["model"]["init_weights"] = str(last)
    (tmp_path / "val.yaml").write_text(yaml.safe_dump(config))
    mono_config = load_mono_config(tmp_path / "val.yaml")
    data = MonoDataModule(mono_config, progress=False)
    data.prepare_data()
    data.setup()
    module = MonoModule(mono_config).eval()
    validation = []
    with torch.no_grad():
        for batch in data.val_dataloader():
            absrel, fitted = module.validation_absrel(module(batch["x"]), batch)
            assert bool(fitted.all())
            validation += absrel.tolist()

    evaluation = run_mono_eval(
        MonoEvalConfig(checkpoint=str(last), dataset=f"tartanair:{frames}", out=tmp_path / "eval", figures=0),
        progress=False,
    )
    assert len(validation) == len(evaluation.per_frame) == 3
    # One function on the same inputs; eval-mono's network input passes through MiDaS's resize (here to the same
    # size), which leaves float32 rounding, ~1e-7. A different fit or clamp would differ by orders more.
    assert [f["absrel"] for f in evaluation.per_frame] == pytest.approx(validation, rel=1e-6, abs=0)
    assert len(set(validation)) == 3 and all(0 < v < 1 for v in validation)  # three frames, three real numbers


BASIC_CONFIGS = (
    "mono_dataset_basic.yaml",
    "mono_cpu_basic.yaml",
    "mono_sml_learned_basic.yaml",
    "mono_sml_simulated_basic.yaml",
)


def test_the_primitive_room_runs_are_the_acceptance_recipes_on_other_data():
    """docs/results/2026-12-23-mono-cpu-learning.md compares the furnished and the primitive rooms under one recipe:
    each X_basic.yaml is X.yaml but for the worlds (indoor-basic), the data folder (runs/mono_basic), the weights
    and the output folders."""
    configs = ROOT / "training" / "configs"
    assert sorted(p.name for p in configs.glob("*_basic.yaml")) == sorted(BASIC_CONFIGS)
    for name in BASIC_CONFIGS:
        text = (configs / name).read_text()
        assert "runs/mono_small" not in text and "family: indoor\n" not in text
        furnished_text = text.replace("runs/mono_basic", "runs/mono_small").replace("indoor-basic", "indoor")
        furnished = yaml.safe_load(furnished_text.replace("_basic", ""))
        assert furnished == yaml.safe_load((configs / name.replace("_basic", "")).read_text()), name
    assert [f.family for f in load_config(configs / "mono_dataset_basic.yaml").families] == ["indoor-basic"]
    assert load_mono_config(configs / "mono_cpu_basic.yaml").data.val.root == "runs/mono_basic"


def test_bad_input_ends_in_one_message_and_exit_status_2(trained, tmp_path, capsys, monkeypatch):
    tmp, _ = trained
    monkeypatch.chdir(tmp)
    run_here = functools.partial(run_in_process, capsys)  # the first case below goes through `python -m visynth`
    last = tmp / "run" / "checkpoints" / "last.ckpt"
    result = run_visynth(
        "eval-mono",
        "--checkpoint",
        "midas_small:/no/such.pt",
        "--dataset",
        f"tartanair:{tmp / 'val'}",
        "--out",
        str(tmp_path / "e"),
        cwd=tmp,
    )
    assert result.returncode == 2 and "/no/such.pt" in result.stderr and "not found" in result.stderr
    # Foreign keys: a train-mono checkpoint of a small encoder is not MiDaS-small.
    result = run_here(
        "eval-mono",
        "--checkpoint",
        f"midas_small:{last}",
        "--baseline",
        str(last),
        "--dataset",
        f"tartanair:{tmp / 'val'}",
        "--out",
        str(tmp_path / "e"),
    )
    assert result.returncode == 2 and "foreign key" in result.stderr and "Traceback" not in result.stderr
    # A dataset without ground truth in range (all depth beyond the protocol's 50 m).
    far = write_tartanair(tmp_path / "far", 2, 3, depth_scale=100.0)
    result = run_here(
        "eval-mono",
        "--checkpoint",
        str(last),
        "--dataset",
        f"tartanair:{far}",
        "--quiet",
        "--out",
        str(tmp_path / "e"),
    )
    assert result.returncode == 2 and "needs ground truth" in result.stderr
    config = yaml.safe_load((tmp / "mono.yaml").read_text())
    config["data"]["sources"] = [{"kind": "tartanair", "root": str(far)}]
    config["data"]["valid_range"] = [0.1, 50.0]
    config["data"]["cache_dir"] = str(tmp_path / "cache")
    (tmp_path / "far.yaml").write_text(yaml.safe_dump(config))
    result = run_here("train-mono", "--config", str(tmp_path / "far.yaml"))
    assert result.returncode == 2 and "needs ground truth" in result.stderr
    assert not list((tmp_path / "cache").glob("*.h5"))  # nothing half-written
    for bad, message in (({"no_surface": "zero"}, "rendered visynth data only"), ({"weight": 0}, "weight")):
        config["data"]["sources"] = [{"kind": "tartanair", "root": str(far), **bad}]
        (tmp_path / "bad.yaml").write_text(yaml.safe_dump(config))
        result = run_here("train-mono", "--config", str(tmp_path / "bad.yaml"))
        assert result.returncode == 2 and message in result.stderr, result.stderr[-500:]


def test_a_trained_mono_network_on_onnx_runtime_gives_torchs_depth(trained, tmp_path, capsys):
    """`visynth export-model` takes the train-mono checkpoint; `--runtime onnx` (exported in memory) and the
    exported .onnx (visynth:FILE.onnx) give the torch network's inverse depth to 1e-4 relative, and eval-mono's
    scores on all three runtimes agree."""
    from visynth.eval.mono import MonoEvalConfig, run_mono_eval
    from visynth.training.mono.spec import MonoChoice
    from visynth.training.onnx import PARITY_RTOL, max_relative_error, read_metadata

    tmp, _ = trained
    last = tmp / "run" / "checkpoints" / "last.ckpt"
    r = run_in_process(capsys, "export-model", last, "--out", tmp_path / "mono.onnx", "--threads", "1")
    assert r.returncode == 0, r.stderr
    meta = read_metadata(tmp_path / "mono.onnx")
    assert meta["kind"] == "mono" and meta["mono"]["network"]["encoder"] == "mobilenetv3_small_100"
    rgb = np.random.default_rng(3).integers(0, 256, (48, 80, 3), dtype=np.uint8)
    estimators = {
        runtime: MonoChoice.parse(f"visynth:{path}").build("cpu", runtime)
        for runtime, path in (("torch", last), ("onnx", last), ("file", tmp_path / "mono.onnx"))
    }
    assert "ONNX Runtime" in estimators["onnx"].label and "ONNX Runtime" not in estimators["torch"].label
    predictions = {k: e.predict(rgb) for k, e in estimators.items()}
    assert predictions["torch"].shape == (48, 80) and np.ptp(predictions["torch"]) > 0
    for runtime in ("onnx", "file"):
        assert max_relative_error(predictions[runtime], predictions["torch"], peak=True) < PARITY_RTOL

    frames = write_tartanair(tmp_path / "frames", 2, 4)
    scores = {}
    for runtime, checkpoint, baseline in (("torch", last, None), ("onnx", last, None), ("onnx", "mono.onnx", last)):
        checkpoint = tmp_path / checkpoint if checkpoint == "mono.onnx" else checkpoint
        config = MonoEvalConfig(
            checkpoint=str(checkpoint),
            dataset=f"tartanair:{frames}",
            out=tmp_path / f"eval_{runtime}_{Path(checkpoint).suffix[1:]}",
            baseline=None if baseline is None else str(baseline),
            figures=0,
            runtime=runtime,
        )
        scores[(runtime, Path(checkpoint).suffix)] = [f["absrel"] for f in run_mono_eval(config, False).per_frame]
    want = scores[("torch", ".ckpt")]
    assert len(want) == 2 and all(v > 0 for v in want)
    for got in scores.values():
        assert got == pytest.approx(want, rel=PARITY_RTOL)


def test_eval_mono_takes_runtime_and_refuses_what_it_cannot_run(trained, tmp_path, capsys):
    tmp, _ = trained
    last = tmp / "run" / "checkpoints" / "last.ckpt"
    frames = write_tartanair(tmp_path / "frames", 1, 5)
    base = ["eval-mono", "--dataset", f"tartanair:{frames}", "--figures", "0", "--quiet", "--threads", "1"]
    r = run_in_process(capsys, *base, "--checkpoint", last, "--runtime", "onnx", "--out", tmp_path / "e")
    assert r.returncode == 0, r.stderr
    assert "ONNX Runtime" in (tmp_path / "e" / "results.md").read_text()
    for args, words in (
        (["--checkpoint", last, "--runtime", "tensorrt"], "--runtime 'tensorrt' is unknown"),
        (["--checkpoint", last, "--runtime", "onnx", "--device", "cuda"], "--runtime onnx runs on the CPU"),
        (["--checkpoint", tmp_path / "missing.onnx"], "missing.onnx: weights file not found"),
    ):
        r = run_in_process(capsys, *base, *args, "--out", tmp_path / "refused")
        assert r.returncode == 2 and words in r.stderr and r.stderr.count("\n") == 1, (args, r.stderr)
    assert not (tmp_path / "refused").exists()
