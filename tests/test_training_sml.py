"""ScaleMapLearner: layout and size of the official network, its output formula, and strict checkpoints."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import timm
import torch

from visynth.base.errors import InputError
from visynth.training import sml
from visynth.training.inputs import inference_network
from visynth.training.sml import InputSpec, ScaleMapLearner, fold_batch_norm, load_checkpoint, save_checkpoint

H, W = 64, 64


def _randomise(model: torch.nn.Module, seed: int) -> torch.nn.Module:
    """Random weights and BN statistics everywhere, so equal outputs mean every tensor was loaded."""
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, tensor in model.state_dict().items():
            if tensor.dtype.is_floating_point:
                values = torch.rand(tensor.shape, generator=generator)
                tensor.copy_(0.5 + values if name.endswith("running_var") else 0.1 * (values - 0.5))
    return model.eval()


@pytest.fixture(scope="module")
def model() -> ScaleMapLearner:
    torch.manual_seed(0)
    return _randomise(ScaleMapLearner(), seed=1)


def _inputs(batch: int = 1, channels: int = 2, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    x = torch.rand((batch, channels, H, W), generator=generator)
    ga_inv = 0.2 + 2.0 * torch.rand((batch, 1, H, W), generator=generator)  # 0.5 .. 5 m
    return x, ga_inv


def test_parameter_count_is_midas_small_with_a_two_channel_stem(model):
    # 21,320,608 = 63 (first: 2->3 conv + BN) + 6,422,016 (lite3 stem..blocks[6]) + 14,898,529 (decoder);
    # the unused resConfUnit1 of refinenet4 is part of the official layout and of the paper's "21.3 M".
    assert sml.parameter_count(model) == 21_320_608
    assert sml.parameter_count(model.first) == 2 * 3 * 9 + 3 + 2 * 3
    assert abs(sml.parameter_count(model) - 21.3e6) < 0.05e6


def test_state_dict_keys_follow_the_official_layout(model):
    state = model.state_dict()
    prefixes = ("first.", "pretrained.layer1.", "pretrained.layer2.", "pretrained.layer3.", "pretrained.layer4.")
    prefixes += tuple(f"scratch.layer{n}_rn." for n in range(1, 5)) + tuple(
        f"scratch.refinenet{n}." for n in range(1, 5)
    )
    prefixes += ("scratch.output_conv.output_conv.",)
    assert all(key.startswith(prefixes) for key in state)
    assert state["first.0.weight"].shape == (3, 2, 3, 3)
    assert state["pretrained.layer1.0.weight"].shape == (32, 3, 3, 3)  # conv_stem
    assert "pretrained.layer1.1.running_var" in state  # bn1
    assert not any(k.startswith("pretrained.layer1.2.") for k in state)  # act1: no tensors, index kept
    assert "pretrained.layer1.3.0.conv_dw.weight" in state  # blocks[0]
    assert state["pretrained.layer4.1.0.conv_pwl.weight"].shape[0] == 384  # blocks[6]
    assert state["scratch.layer4_rn.weight"].shape == (512, 384, 3, 3)
    assert state["scratch.refinenet4.out_conv.weight"].shape == (256, 512, 1, 1)
    assert state["scratch.refinenet1.out_conv.weight"].shape == (64, 64, 1, 1)
    for index, shape in ((0, (32, 64, 3, 3)), (2, (32, 32, 3, 3)), (4, (1, 32, 1, 1))):
        assert state[f"scratch.output_conv.output_conv.{index}.weight"].shape == shape


def test_encoder_channels_and_strides(model):
    x = torch.zeros(1, 3, H, W)
    shapes = []
    for layer in (model.pretrained.layer1, model.pretrained.layer2, model.pretrained.layer3, model.pretrained.layer4):
        x = layer(x)
        shapes.append(tuple(x.shape[1:]))
    assert shapes == [(32, H // 4, W // 4), (48, H // 8, W // 8), (136, H // 16, W // 16), (384, H // 32, W // 32)]


def test_forward_shapes_range_and_determinism(model):
    x, ga_inv = _inputs(batch=2)
    with torch.no_grad():
        inverse_depth, scales = model(x, ga_inv)
        again, _ = model(x, ga_inv)
    assert inverse_depth.shape == scales.shape == (2, 1, H, W)
    assert torch.equal(inverse_depth, again)
    assert torch.all(scales >= 0)
    assert torch.all((inverse_depth >= 1 / 8.0 - 1e-7) & (inverse_depth <= 1 / 0.1 + 1e-6))
    # Away from the clamp the output is exactly scales x GA inverse depth.
    inside = (inverse_depth > 1 / 8.0) & (inverse_depth < 10.0)
    assert inside.float().mean() > 0.5
    torch.testing.assert_close(inverse_depth[inside], (scales * ga_inv)[inside])


def _zero_head(head: sml.OutputConv, bias: float) -> None:
    with torch.no_grad():
        head.output_conv[4].weight.zero_()
        head.output_conv[4].bias.fill_(bias)


def test_scale_is_relu_of_one_plus_residual_and_output_is_clamped():
    torch.manual_seed(0)
    net = ScaleMapLearner().eval()
    x, ga_inv = _inputs()
    _zero_head(net.scratch.output_conv, 0.0)  # r = 0 -> scale 1 -> output = GA depth
    with torch.no_grad():
        inverse_depth, scales = net(x, ga_inv)
    assert torch.equal(scales, torch.ones_like(scales))
    torch.testing.assert_close(inverse_depth, ga_inv)
    _zero_head(net.scratch.output_conv, 0.5)  # r = 0.5 -> scale 1.5
    with torch.no_grad():
        inverse_depth, scales = net(x, ga_inv)
    torch.testing.assert_close(scales, torch.full_like(scales, 1.5))
    torch.testing.assert_close(inverse_depth, (1.5 * ga_inv).clamp(1 / 8.0, 10.0))
    _zero_head(net.scratch.output_conv, -3.0)  # ReLU(1 - 3) = 0 -> clamped at 1/8 m^-1 (8 m)
    with torch.no_grad():
        inverse_depth, scales = net(x, ga_inv)
    assert torch.equal(scales, torch.zeros_like(scales))
    torch.testing.assert_close(inverse_depth, torch.full_like(inverse_depth, 1 / 8.0))
    net.depth_range = None
    with torch.no_grad():
        inverse_depth, _ = net(x, ga_inv)
    assert torch.equal(inverse_depth, torch.zeros_like(inverse_depth))


def test_shift_head_adds_a_dense_shift():
    torch.manual_seed(0)
    net = ScaleMapLearner(shift_head=True).eval()
    assert net.has_shift_head
    assert any(k.startswith("scratch.output_conv_shift.output_conv.4.") for k in net.state_dict())
    _zero_head(net.scratch.output_conv, 0.0)
    _zero_head(net.scratch.output_conv_shift, 0.05)
    x, ga_inv = _inputs()
    with torch.no_grad():
        inverse_depth, scales = net(x, ga_inv)
    torch.testing.assert_close(inverse_depth, (ga_inv + 0.05).clamp(1 / 8.0, 10.0))


def test_bad_input_shapes_are_input_errors(model):
    x, ga_inv = _inputs()
    with pytest.raises(InputError, match="multiples of 32"):
        model(x[..., :48], ga_inv[..., :48])
    with pytest.raises(InputError, match="B x 2 x H x W"):
        model(torch.zeros(1, 3, H, W), ga_inv)
    with pytest.raises(InputError, match="GA inverse depth"):
        model(x, ga_inv[..., :32])


def test_checkpoint_round_trip_is_strict_and_identical(model, tmp_path):
    path = save_checkpoint(model, tmp_path / "sml.ckpt", epoch=3, global_step=7)
    raw = torch.load(path, map_location="cpu", weights_only=True)
    assert raw["epoch"] == 3 and raw["global_step"] == 7
    assert all(k.startswith("model.") for k in raw["state_dict"])
    loaded = load_checkpoint(path)
    assert not loaded.training
    x, ga_inv = _inputs(seed=5)
    with torch.no_grad():
        expected, expected_scales = model(x, ga_inv)
        got, got_scales = loaded(x, ga_inv)
    assert torch.equal(got, expected) and torch.equal(got_scales, expected_scales)
    assert loaded.inputs == InputSpec(("ga_depth", "scaffolding"))


def test_official_layout_lightning_checkpoint_loads_strictly(model, tmp_path):
    # What a LightningModule holding the network as `self.model` writes, with Lightning's own extras.
    import argparse

    checkpoint = {
        "epoch": 19,
        "global_step": 1000,
        "pytorch-lightning_version": "1.6.0",
        "state_dict": {f"model.{k}": v.clone() for k, v in model.state_dict().items()},
        "loops": {},
        "callbacks": {},
        "optimizer_states": [],
        "lr_schedulers": [],
        "hparams_name": "kwargs",
        "hyper_parameters": {"args": argparse.Namespace(lr=5e-4, depth_predictor="dpt_hybrid", nsamples=150)},
    }
    path = tmp_path / "sml_model.dpredictor.dpt_hybrid.nsamples.150.ckpt"
    torch.save(checkpoint, path)
    loaded = load_checkpoint(path)
    assert loaded.depth_range == sml.VOID_DEPTH_RANGE
    x, ga_inv = _inputs(seed=9)
    with torch.no_grad():
        assert torch.equal(loaded(x, ga_inv)[0], model(x, ga_inv)[0])


def test_checkpoint_written_by_a_lightning_trainer_loads(tmp_path):
    import lightning

    class Module(lightning.LightningModule):
        def __init__(self) -> None:
            super().__init__()
            self.save_hyperparameters({"lr": 1e-3})
            self.model = ScaleMapLearner()

        def training_step(self, batch, _):
            x, ga_inv = batch
            inverse_depth, _ = self.model(x, ga_inv)
            return (inverse_depth - ga_inv).abs().mean()

        def configure_optimizers(self):
            return torch.optim.AdamW(self.parameters(), lr=1e-3)

    torch.manual_seed(0)
    data = torch.utils.data.TensorDataset(*_inputs(batch=2))
    module = Module()
    trainer = lightning.Trainer(
        max_steps=1,
        accelerator="cpu",
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        default_root_dir=tmp_path,
    )
    trainer.fit(module, torch.utils.data.DataLoader(data, batch_size=2))
    path = tmp_path / "trained.ckpt"
    trainer.save_checkpoint(path)
    loaded = load_checkpoint(path)
    module.model.eval()
    x, ga_inv = _inputs(seed=2)
    with torch.no_grad():
        assert torch.equal(loaded(x, ga_inv)[0], module.model(x, ga_inv)[0])


def _saved_state(model, tmp_path, edit) -> Path:
    state = {f"model.{k}": v for k, v in model.state_dict().items()}
    edit(state)
    path = tmp_path / "edited.ckpt"
    torch.save({"state_dict": state, "epoch": 0}, path)
    return path


def test_foreign_and_missing_keys_are_named(model, tmp_path):
    def add_foreign(state):
        state["model.scratch.refinenet5.out_conv.weight"] = torch.zeros(1)

    with pytest.raises(InputError, match=r"1 foreign key\(s\): model\.scratch\.refinenet5\.out_conv\.weight"):
        load_checkpoint(_saved_state(model, tmp_path, add_foreign))

    def drop(state):
        del state["model.scratch.layer2_rn.weight"]

    with pytest.raises(InputError, match=r"missing key\(s\): model\.scratch\.layer2_rn\.weight"):
        load_checkpoint(_saved_state(model, tmp_path, drop))

    def outside(state):
        state["loss.weights"] = torch.ones(3)

    with pytest.raises(InputError, match=r"outside 'model\.\*', e\.g\. loss\.weights"):
        load_checkpoint(_saved_state(model, tmp_path, outside))

    def reshape(state):
        state["model.scratch.layer1_rn.weight"] = torch.zeros(64, 32, 1, 1)

    with pytest.raises(InputError, match="shapes do not match"):
        load_checkpoint(_saved_state(model, tmp_path, reshape))


def test_many_foreign_keys_are_summarised(model, tmp_path):
    def rename(state):
        for key in [k for k in state if k.startswith("model.scratch.")]:
            state[key.replace("model.scratch.", "model.decoder.")] = state.pop(key)

    with pytest.raises(InputError) as error:
        load_checkpoint(_saved_state(model, tmp_path, rename))
    message = str(error.value)
    assert "model.decoder." in message and "more)" in message and "missing" in message
    assert len(message) < 1200


def test_unreadable_and_untrusted_files(tmp_path, model):
    with pytest.raises(InputError, match="not found"):
        load_checkpoint(tmp_path / "absent.ckpt")
    garbage = tmp_path / "garbage.ckpt"
    # Each fails differently inside torch's unpickler (UnpicklingError, KeyError: 101, IndexError): one message.
    for content in (b"not a checkpoint at all", b"hello world\n", b"\x80\x02]q\x00."):
        garbage.write_bytes(content)
        with pytest.raises(InputError, match="garbage.ckpt: not a checkpoint that visynth can read"):
            load_checkpoint(garbage)
    with pytest.raises(InputError, match="is a folder; expected a checkpoint file"):
        load_checkpoint(tmp_path)
    # A pickled object of an arbitrary class is refused unless the caller trusts the file.
    path = tmp_path / "objects.ckpt"
    torch.save(
        {
            "state_dict": {f"model.{k}": v for k, v in model.state_dict().items()},
            "hyper_parameters": {"root": Path("/data")},
        },
        path,
    )
    with pytest.raises(InputError, match="trusted=True"):
        load_checkpoint(path)
    assert isinstance(load_checkpoint(path, trusted=True), ScaleMapLearner)
    not_sml = tmp_path / "not_sml.ckpt"
    torch.save({"state_dict": {"model.conv.weight": torch.zeros(1)}}, not_sml)
    with pytest.raises(InputError, match="not an SML checkpoint"):
        load_checkpoint(not_sml)


def test_other_input_channels_and_shift_head_round_trip(tmp_path):
    torch.manual_seed(0)
    spec = InputSpec(("ga_depth", "scaffolding", "confidence", "rgb"))
    net = _randomise(ScaleMapLearner.for_inputs(spec, shift_head=True, depth_range=(0.1, 80.0)), seed=3)
    assert net.in_channels == 6 and net.first[0].weight.shape == (3, 6, 3, 3)
    loaded = load_checkpoint(save_checkpoint(net, tmp_path / "six.ckpt"))
    assert loaded.in_channels == 6 and loaded.has_shift_head and loaded.inputs == spec
    assert loaded.depth_range == (0.1, 80.0)
    assert load_checkpoint(tmp_path / "six.ckpt", depth_range=(0.2, 5.0)).depth_range == (0.2, 5.0)
    x, ga_inv = _inputs(channels=6)
    with torch.no_grad():
        assert torch.equal(loaded(x, ga_inv)[0], net(x, ga_inv)[0])


def test_encoder_weights_come_from_a_local_timm_file(tmp_path):
    torch.manual_seed(4)
    effnet = timm.create_model(sml.ENCODER_NAME, pretrained=False)
    state = effnet.state_dict()
    torch.save(state, tmp_path / "lite3.pth")
    from safetensors.torch import save_file

    save_file({k: v.contiguous() for k, v in state.items()}, tmp_path / "lite3.safetensors")
    for name in ("lite3.pth", "lite3.safetensors"):
        torch.manual_seed(0)
        net = ScaleMapLearner(encoder_weights=tmp_path / name)
        assert torch.equal(net.pretrained.layer1[0].weight, state["conv_stem.weight"])
        assert torch.equal(net.pretrained.layer1[1].running_var, state["bn1.running_var"])
        assert torch.equal(net.pretrained.layer4[1][0].conv_pwl.weight, state["blocks.6.0.conv_pwl.weight"])
    foreign = dict(state)
    foreign["blocks.9.0.conv_pw.weight"] = torch.zeros(1)
    torch.save(foreign, tmp_path / "foreign.pth")
    with pytest.raises(InputError, match=r"foreign key\(s\): blocks\.9\.0\.conv_pw\.weight"):
        ScaleMapLearner(encoder_weights=tmp_path / "foreign.pth")
    with pytest.raises(InputError, match="not found"):
        ScaleMapLearner(encoder_weights=tmp_path / "absent.pth")


def test_input_spec_counts_and_validation():
    assert InputSpec().count == 2
    assert InputSpec.parse("ga_depth, scaffolding,rgb").count == 5
    with pytest.raises(InputError, match="unknown channel"):
        InputSpec(("ga_depth", "lidar"))
    with pytest.raises(InputError, match="twice"):
        InputSpec(("ga_depth", "ga_depth"))
    with pytest.raises(InputError, match="make 3 channels, not 2"):
        ScaleMapLearner(2, inputs=("ga_depth", "scaffolding", "grayscale"))
    with pytest.raises(InputError, match="depth_range"):
        ScaleMapLearner(depth_range=(8.0, 0.1))


def test_stack_inputs_builds_each_named_channel():
    rng = np.random.default_rng(0)
    ga = rng.uniform(0.2, 2.0, (H, W)).astype(np.float32)
    scaffold = rng.uniform(0.5, 1.5, (H, W)).astype(np.float32)
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[:, W // 2 :] = (200, 100, 50)  # one vertical edge
    valid = np.zeros((H, W), bool)
    valid[10, 20] = True
    spec = InputSpec(("ga_depth", "scaffolding", "confidence", "gradients", "grayscale", "rgb"))
    stacked = sml.stack_inputs(spec, ga, scaffold, rgb=rgb, sparse_valid=valid)
    assert stacked.shape == (spec.count, H, W) and stacked.dtype == np.float32
    assert np.array_equal(stacked[0], ga) and np.array_equal(stacked[1], scaffold)
    confidence = stacked[2]
    assert confidence[10, 20] == pytest.approx(1.0) and confidence[10, 23] > 0  # dilated by a 7x7 disc
    assert confidence[10, 27] == 0 and confidence[40, 20] == 0  # radius 3 + blur 2
    gradients = stacked[3]
    assert gradients.max() == pytest.approx(1.0)
    assert np.all(gradients[:, : W // 2 - 2] == 0) and np.all(gradients[:, W // 2 + 2 :] == 0)
    gray = 0.299 * 200 + 0.587 * 100 + 0.114 * 50
    assert stacked[4, 0, -1] == pytest.approx(gray / 255.0, abs=1 / 255)
    assert np.allclose(stacked[5:, 0, -1], np.array([200, 100, 50]) / 255.0)
    with pytest.raises(InputError, match="RGB image"):
        sml.stack_inputs(spec, ga, scaffold, sparse_valid=valid)
    with pytest.raises(InputError, match="validity mask"):
        sml.stack_inputs(InputSpec(("ga_depth", "confidence")), ga, scaffold)


def test_seeded_construction_is_reproducible():
    torch.manual_seed(11)
    a = ScaleMapLearner()
    torch.manual_seed(11)
    b = ScaleMapLearner()
    assert all(torch.equal(a.state_dict()[k], v) for k, v in b.state_dict().items())


def test_folding_batch_norm_keeps_the_outputs_and_leaves_no_batch_norm():
    torch.manual_seed(0)
    model = ScaleMapLearner().eval()
    with torch.no_grad():  # statistics far from the identity, so a missed or wrong fold shows
        for module in model.modules():
            if isinstance(module, torch.nn.BatchNorm2d):
                module.running_mean.uniform_(-0.5, 0.5)
                module.running_var.uniform_(0.5, 2.0)
                module.weight.uniform_(0.5, 1.5)
                module.bias.uniform_(-0.2, 0.2)
    folded = fold_batch_norm(model)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in folded.modules())
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules())  # the original is untouched
    x, ga = torch.rand(1, 2, 64, 96), 0.2 + torch.rand(1, 1, 64, 96)
    fast = inference_network(model)
    with torch.inference_mode():
        (depth, scales), (depth_f, scales_f) = model(x, ga), folded(x, ga)
        depth_cl, scales_cl = fast(x.contiguous(memory_format=torch.channels_last), ga)
    for a, b in ((scales, scales_f), (depth, depth_f), (scales, scales_cl), (depth, depth_cl)):
        assert float((a - b).abs().max()) <= 1e-5 * float(a.abs().max())
    assert float((scales - 1).abs().max()) > 1e-3  # the network does something, so equality means something


def test_scaffolding_base_starts_at_the_scaffolding_and_round_trips(tmp_path):
    """scale_base "scaffolding": ReLU(1 + r) multiplies the scaffolding; the zeroed last convolution makes an
    untrained network return GA x scaffolding exactly, and the checkpoint records the base."""
    torch.manual_seed(0)
    net = ScaleMapLearner(scale_base="scaffolding", depth_range=None).eval()
    x, ga_inv = _inputs()
    scaffold = 0.5 + torch.rand(ga_inv.shape, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        inverse_depth, scales = net(x, ga_inv, scaffold)
    torch.testing.assert_close(scales, scaffold)
    torch.testing.assert_close(inverse_depth, ga_inv * scaffold)
    _zero_head(net.scratch.output_conv, 0.5)  # r = 0.5: 1.5 times the scaffolding
    with torch.no_grad():
        inverse_depth, scales = net(x, ga_inv, scaffold)
    torch.testing.assert_close(scales, 1.5 * scaffold)
    with pytest.raises(InputError, match="scaffolding must be B x 1 x H x W"):
        net(x, ga_inv)
    loaded = load_checkpoint(save_checkpoint(net, tmp_path / "scaffold.ckpt"))
    assert loaded.scale_base == "scaffolding"
    with torch.no_grad():
        torch.testing.assert_close(loaded(x, ga_inv, scaffold)[0], inverse_depth)
    # VI-Depth's base ignores the scaffolding, and an official checkpoint (no record) loads with it
    assert load_checkpoint(save_checkpoint(ScaleMapLearner(), tmp_path / "ga.ckpt")).scale_base == "ga"
    with pytest.raises(InputError, match="scale_base: unknown 'depth'"):
        ScaleMapLearner(scale_base="depth")
