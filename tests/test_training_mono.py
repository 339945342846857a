"""Monocular depth estimators: MiDaS small's official layout, HF folders, precomputed maps, the stand-in."""

from __future__ import annotations

import sys

import cv2
import numpy as np
import pytest
import torch

from visynth.base.errors import InputError
from visynth.training.mono.checkpoint import save_midas_small
from visynth.training.mono.midas_small import MidasSmallEstimator
from visynth.training.mono.network import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    MIDAS_SMALL_FILE,
    midas_small_input_size,
    midas_small_network,
)
from visynth.training.mono.pfm import read_pfm, write_pfm
from visynth.training.mono.simulated import SimulatedEstimator
from visynth.training.mono.spec import make_estimator

H, W = 48, 64


def _rgb(seed: int = 0, shape=(H, W)) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (*shape, 3), dtype=np.uint8)


# --------------------------------------------------------------------------------------------------------
# MiDaS small


@pytest.fixture(scope="module")
def midas_file(tmp_path_factory):
    torch.manual_seed(0)
    network = midas_small_network().eval()
    path = save_midas_small(network, tmp_path_factory.mktemp("midas") / MIDAS_SMALL_FILE)
    return network, path


def test_midas_small_input_size_follows_midas_resize_rules():
    assert midas_small_input_size(480, 640) == (192, 256)
    assert midas_small_input_size(288, 384) == (192, 256)
    assert midas_small_input_size(500, 500) == (256, 256)
    assert midas_small_input_size(100, 300) == (96, 256)  # 85.3 rounds to 96
    assert midas_small_input_size(1080, 1920) == (128, 256)  # 144: round(4.5) = 4 (numpy rounds half to even)
    assert midas_small_input_size(256, 270) == (256, 256)  # 242.7 rounds up to 256, still within the bound
    assert midas_small_input_size(250, 251) == (256, 256)  # the upper bound caps 256.0 (no floor needed)
    assert midas_small_input_size(90, 1000) == (32, 256)  # 23 rounds to 32 at the least


def test_midas_small_official_key_layout(midas_file):
    network, _ = midas_file
    state = network.state_dict()
    assert "scratch.output_conv.0.weight" in state and "scratch.output_conv.4.bias" in state
    assert not any("output_conv.output_conv" in k for k in state)
    assert state["pretrained.layer1.0.weight"].shape == (32, 3, 3, 3)
    assert not any(k.startswith("first.") for k in state)
    assert isinstance(network.scratch.output_conv[5], torch.nn.ReLU)  # MiDaS output is non-negative
    # MiDaS small (21.3 M with SML's 2-channel stem) is 21,320,545 parameters: the SML minus `first`.
    assert sum(p.numel() for p in network.parameters()) == 21_320_608 - 63


def test_midas_small_loads_strictly_and_predicts(midas_file, tmp_path):
    network, path = midas_file
    estimator = make_estimator("midas_small", weights=path)
    assert not estimator.is_stand_in and "midas_small" in estimator.label
    for name, tensor in network.state_dict().items():
        assert torch.equal(estimator.network.state_dict()[name], tensor)
    rgb = _rgb()
    out = estimator.predict(rgb)
    assert out.shape == (H, W) and out.dtype == np.float32 and np.all(np.isfinite(out))
    assert np.array_equal(out, estimator.predict(rgb))
    # A MiDaS training checkpoint wraps the weights as {"model": ..., "optimizer": ...}.
    torch.save({"model": network.state_dict(), "optimizer": {}}, tmp_path / "train.pt")
    assert np.array_equal(make_estimator("midas_small", weights=tmp_path / "train.pt").predict(rgb), out)
    # --runtime onnx: the same network on ONNX Runtime (training.onnx.OnnxMono), torch's map to 1e-4 of its peak.
    from visynth.training.onnx import PARITY_RTOL, max_relative_error

    on_onnx = make_estimator("midas_small", weights=path, runtime="onnx")
    assert "ONNX Runtime" in on_onnx.label
    assert max_relative_error(on_onnx.predict(rgb), out, peak=True) < PARITY_RTOL


def test_midas_small_rejects_foreign_keys(midas_file, tmp_path):
    network, _ = midas_file
    state = dict(network.state_dict())
    state["scratch.output_conv.output_conv.0.weight"] = state.pop("scratch.output_conv.0.weight")
    torch.save(state, tmp_path / "bad.pt")
    with pytest.raises(InputError, match=r"foreign key\(s\): scratch\.output_conv\.output_conv\.0\.weight"):
        make_estimator("midas_small", weights=tmp_path / "bad.pt")
    with pytest.raises(InputError, match="not found"):
        make_estimator("midas_small", weights=tmp_path / "absent.pt")


def test_midas_small_network_matches_manual_preprocessing(midas_file):
    network, path = midas_file
    estimator = MidasSmallEstimator(path)
    rgb = _rgb(3, shape=(96, 128))  # runs at 192 x 256
    image = cv2.resize(rgb.astype(np.float32) / 255, (256, 192), interpolation=cv2.INTER_CUBIC)
    image = (image - np.array(IMAGENET_MEAN, np.float32)) / np.array(IMAGENET_STD, np.float32)
    with torch.no_grad():
        raw = network(torch.from_numpy(image.transpose(2, 0, 1).copy())[None])
        expected = torch.nn.functional.interpolate(raw[:, None], size=(96, 128), mode="bicubic", align_corners=False)
    np.testing.assert_allclose(estimator.predict(rgb), expected[0, 0].numpy(), rtol=1e-5, atol=1e-6)


# --------------------------------------------------------------------------------------------------------
# Hugging Face


def _tiny_dpt_folder(folder):
    transformers = pytest.importorskip("transformers", reason="transformers is an optional extra")
    try:
        config = transformers.DPTConfig(
            hidden_size=32,
            num_hidden_layers=4,
            num_attention_heads=2,
            intermediate_size=37,
            image_size=32,
            patch_size=8,
            backbone_out_indices=[0, 1, 2, 3],
            neck_hidden_sizes=[8, 8, 16, 16],
            fusion_hidden_size=16,
            reassemble_factors=[4, 2, 1, 0.5],
            head_in_index=-1,
        )
        torch.manual_seed(0)
        transformers.DPTForDepthEstimation(config).save_pretrained(folder)
        transformers.DPTImageProcessor(size={"height": 32, "width": 32}, keep_aspect_ratio=False).save_pretrained(
            folder
        )
    except Exception as error:  # an incompatible transformers version: the extra cannot be tested here
        pytest.skip(f"transformers cannot build a tiny random DPT offline: {error}")
    return folder


def test_hf_folder_model_predicts(tmp_path):
    folder = _tiny_dpt_folder(tmp_path / "dpt")
    estimator = make_estimator("hf", folder=folder)
    assert "dpt" in estimator.label and not estimator.is_stand_in
    out = estimator.predict(_rgb())
    assert out.shape == (H, W) and out.dtype == np.float32 and np.all(np.isfinite(out))
    assert np.array_equal(out, estimator.predict(_rgb()))
    depth_kind = make_estimator("hf", folder=folder, kind="depth").predict(_rgb())
    positive = out > 0
    np.testing.assert_allclose(depth_kind[positive], 1 / out[positive], rtol=1e-5)


def test_hf_errors(tmp_path, monkeypatch):
    try:
        import transformers  # noqa: F401
    except ImportError:
        pass
    else:
        with pytest.raises(InputError, match="no config.json"):
            make_estimator("hf", folder=tmp_path)
    monkeypatch.setitem(sys.modules, "transformers", None)  # as if not installed
    with pytest.raises(InputError, match="pip install transformers"):
        make_estimator("hf", folder=tmp_path)


# --------------------------------------------------------------------------------------------------------
# PFM and precomputed maps


def test_pfm_round_trip_one_and_three_channels(tmp_path):
    rng = np.random.default_rng(1)
    gray = rng.normal(size=(5, 7)).astype(np.float32)
    color = rng.normal(size=(4, 6, 3)).astype(np.float32)
    assert np.array_equal(read_pfm(write_pfm(tmp_path / "g.pfm", gray)), gray)
    assert np.array_equal(read_pfm(write_pfm(tmp_path / "c.pfm", color)), color)
    raw = (tmp_path / "g.pfm").read_bytes()
    assert raw.startswith(b"Pf\n7 5\n-1.0\n")
    # Rows are stored bottom-up: the first stored row is the image's last row.
    first_row = np.frombuffer(raw[len(b"Pf\n7 5\n-1.0\n") :][: 7 * 4], dtype="<f4")
    assert np.array_equal(first_row, gray[-1])


def test_pfm_big_endian_and_bad_files(tmp_path):
    image = np.arange(6, dtype=np.float32).reshape(2, 3)
    (tmp_path / "be.pfm").write_bytes(b"Pf\n3 2\n1.0\n" + np.flipud(image).astype(">f4").tobytes())
    assert np.array_equal(read_pfm(tmp_path / "be.pfm"), image)
    (tmp_path / "short.pfm").write_bytes(b"Pf\n3 2\n-1.0\n" + b"\0" * 8)
    with pytest.raises(InputError, match="shorter"):
        read_pfm(tmp_path / "short.pfm")
    (tmp_path / "not.pfm").write_bytes(b"P6\n3 2\n255\n")
    with pytest.raises(InputError, match="not a PFM"):
        read_pfm(tmp_path / "not.pfm")


def test_precomputed_reads_npy_pfm_and_png_by_frame_name(tmp_path):
    rng = np.random.default_rng(2)
    maps = {name: rng.uniform(0.1, 3.0, (H, W)).astype(np.float32) for name in ("000000", "000001", "000002")}
    np.save(tmp_path / "000000.npy", maps["000000"])
    write_pfm(tmp_path / "000001.pfm", maps["000001"])
    png_values = np.round(maps["000002"] * 1000).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "000002.png"), png_values)
    estimator = make_estimator("precomputed", folder=tmp_path, png_scale=1000.0)
    assert not estimator.is_stand_in and tmp_path.name in estimator.label
    assert np.array_equal(estimator.predict(_rgb(), name="000000"), maps["000000"])
    assert np.array_equal(estimator.predict(_rgb(), name="000001"), maps["000001"])
    np.testing.assert_allclose(estimator.predict(_rgb(), name="000002"), png_values / 1000.0, rtol=1e-6)
    with pytest.raises(InputError, match=r"no 000003\.npy.*000000\.npy"):
        estimator.predict(_rgb(), name="000003")
    with pytest.raises(InputError, match="frame name"):
        estimator.predict(_rgb())


def test_precomputed_depth_kind_resize_and_bad_maps(tmp_path):
    depth = np.full((H // 2, W // 2), 2.0, np.float32)
    depth[0, 0] = 0.0  # no value
    np.save(tmp_path / "a.npy", depth)
    out = make_estimator("precomputed", folder=tmp_path, kind="depth").predict(_rgb(), name="a")
    assert out.shape == (H, W)
    assert np.allclose(out[H // 2 :, W // 2 :], 0.5)  # 1 / 2 m, resized to the image
    np.save(tmp_path / "nan.npy", np.full((H, W), np.nan, np.float32))
    with pytest.raises(InputError, match="NaN or inf"):
        make_estimator("precomputed", folder=tmp_path).predict(_rgb(), name="nan")
    np.save(tmp_path / "wide.npy", np.ones((H, 2 * W), np.float32))
    with pytest.raises(InputError, match="128x48, image is 64x48"):
        make_estimator("precomputed", folder=tmp_path).predict(_rgb(), name="wide")
    write_pfm(tmp_path / "a.pfm", depth)
    with pytest.raises(InputError, match="several maps"):
        make_estimator("precomputed", folder=tmp_path).predict(_rgb(), name="a")
    with pytest.raises(InputError, match="folder not found"):
        make_estimator("precomputed", folder=tmp_path / "absent")
    with pytest.raises(InputError, match="kind must be one of"):
        make_estimator("precomputed", folder=tmp_path, kind="disparity")


# --------------------------------------------------------------------------------------------------------
# Simulated stand-in


def _scene() -> tuple[np.ndarray, np.ndarray]:
    """A slanted floor-to-wall ramp (instance 0) with two boxes in front (instances 3 and 7)."""
    rows = np.linspace(0.0, 1.0, H)[:, None]
    depth = np.broadcast_to(1.5 + 4.0 * (1 - rows), (H, W)).copy()
    instances = np.zeros((H, W), np.int32)
    depth[10:30, 8:28] = 1.2
    instances[10:30, 8:28] = 3
    depth[20:44, 36:60] = 2.5
    instances[20:44, 36:60] = 7
    depth[:4, :] = 0.0  # sky / no value
    return depth.astype(np.float32), instances


def _affine_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float, np.ndarray]:
    a = np.stack([x, np.ones_like(x)], axis=1)
    (s, t), *_ = np.linalg.lstsq(a, y, rcond=None)
    return s, t, y - (s * x + t)


def test_simulated_is_affine_related_up_to_structured_error():
    depth, instances = _scene()
    estimator = make_estimator("simulated", seed=4)
    assert estimator.is_stand_in and "stand-in" in estimator.label
    out = estimator.predict(_rgb(), name="000010", depth=depth, instances=instances)
    assert out.shape == (H, W) and out.dtype == np.float32 and np.all(np.isfinite(out))
    valid = depth > 0
    true_inverse = 1.0 / depth[valid]
    assert np.corrcoef(out[valid], true_inverse)[0, 1] > 0.9
    s, _, residual = _affine_fit(true_inverse.astype(np.float64), out[valid].astype(np.float64))
    assert s > 0
    assert np.sqrt(np.mean(residual**2)) > 0.01 * np.std(out[valid])  # not exactly affine


def test_simulated_object_pushes_scale_each_instance_separately():
    depth, instances = _scene()
    estimator = SimulatedEstimator(seed=1, scale_field=0.0, object_push=0.2, edge_blur_px=0.0, noise=0.0)
    out = estimator.predict(_rgb(), name="f", depth=depth, instances=instances).astype(np.float64)
    valid = depth > 0
    slopes, shifts = [], []
    for k in (0, 3, 7):
        region = valid & (instances == k)
        s, t, residual = _affine_fit(1.0 / depth[region].astype(np.float64), out[region])
        if k == 0:  # the ramp spans many depths: inside one object the map is exactly affine
            assert np.max(np.abs(residual)) < 1e-4 * np.max(np.abs(out))
            slopes.append(s)
            shifts.append(t)
        else:  # a box has one depth: its level gives its own slope given the common shift
            slopes.append((np.mean(out[region]) - shifts[0]) * depth[region][0])
    assert np.min(np.abs(np.diff(sorted(slopes)))) > 0.01 * np.mean(slopes)  # each object pushed differently
    # Without per-object pushes the three objects share one affine map exactly.
    plain = SimulatedEstimator(seed=1, scale_field=0.0, object_push=0.0, edge_blur_px=0.0, noise=0.0)
    out = plain.predict(_rgb(), name="f", depth=depth, instances=instances).astype(np.float64)
    _, _, residual = _affine_fit(1.0 / depth[valid].astype(np.float64), out[valid])
    assert np.max(np.abs(residual)) < 1e-4 * np.max(np.abs(out))
    assert np.allclose(out[~valid], out[~valid][0])  # no depth: infinitely far, the shift alone


def test_simulated_is_seeded_by_seed_and_frame_name():
    depth, instances = _scene()
    a = make_estimator("simulated", seed=2).predict(_rgb(), name="000001", depth=depth, instances=instances)
    b = make_estimator("simulated", seed=2).predict(_rgb(9), name="000001", depth=depth, instances=instances)
    assert np.array_equal(a, b)  # the RGB content never matters
    other_frame = make_estimator("simulated", seed=2).predict(_rgb(), name="000002", depth=depth, instances=instances)
    other_seed = make_estimator("simulated", seed=3).predict(_rgb(), name="000001", depth=depth, instances=instances)
    assert not np.allclose(a, other_frame) and not np.allclose(a, other_seed)


def test_simulated_bad_input():
    depth, instances = _scene()
    estimator = make_estimator("simulated")
    with pytest.raises(InputError, match="needs the ground truth depth"):
        estimator.predict(_rgb(), name="x")
    bad = depth.copy()
    bad[5, 5] = np.nan
    with pytest.raises(InputError, match="finite"):
        estimator.predict(_rgb(), name="x", depth=bad)
    with pytest.raises(InputError, match="instance ids"):
        estimator.predict(_rgb(), name="x", depth=depth, instances=instances[:10])
    with pytest.raises(InputError, match="no valid ground truth"):
        estimator.predict(_rgb(), name="x", depth=np.zeros_like(depth))
    with pytest.raises(InputError, match="noise must be"):
        make_estimator("simulated", noise=-1.0)
    with pytest.raises(InputError, match="unexpected keyword"):
        make_estimator("simulated", blur=2)


def test_registry_and_rgb_checks():
    with pytest.raises(
        InputError,
        match=r"unknown monocular estimator 'dpt'; expected one of simulated, midas_small, visynth, precomputed, hf$",
    ):
        make_estimator("dpt")
    with pytest.raises(InputError, match="uint8 RGB"):
        make_estimator("simulated").predict(np.zeros((H, W), np.uint8), depth=np.ones((H, W)))


def _bench_stand_in():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "bench" / "stand_in.py"
    spec = importlib.util.spec_from_file_location("bench_stand_in", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_object_share_tells_errors_per_whole_object_from_errors_per_part():
    bench = _bench_stand_in()
    rows, cols = np.mgrid[0:48, 0:64]
    depth = 1.0 + 4.0 * cols / 63 + 0.5 * rows / 47  # 1-5.5 m
    instances = 1 + cols // 8  # 8 surfaces, two to an object
    object_of = np.array([0, 1, 1, 2, 2, 3, 3, 4, 4])
    truth = 1.0 / depth
    rng = np.random.default_rng(0)
    per_object = np.exp(0.2 * rng.standard_normal(5))[object_of[instances]]
    per_part = np.exp(0.2 * rng.standard_normal(9))[instances]
    # The affine map leaves a little of the error within each surface, so the share is near 1, not 1.
    assert bench.object_share(truth * per_object, depth, instances, object_of) > 0.95
    # Independent parts: an object's one factor explains about half of what its two parts' factors do.
    assert bench.object_share(truth * per_part, depth, instances, object_of) < 0.8
    # The map's size does not matter (a network's runs at its own): upsampled to the depth's.
    small = cv2.resize((truth * per_object).astype(np.float32), (32, 24), interpolation=cv2.INTER_NEAREST)
    assert bench.object_share(small, depth, instances, object_of) > 0.9
