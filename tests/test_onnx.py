"""The SML and the train-mono network on ONNX Runtime: `visynth export-model` writes a model whose height and
width are dynamic and whose outputs match torch to 1e-4 relative, and `--runtime onnx` gives `visynth infer`
torch's depth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import run_cli, run_in_process
from test_training_infer import checkpoint, frame  # noqa: F401  (the fixture)

from visynth.training.onnx import OPSET, PARITY_RTOL, max_relative_error, read_metadata, session


def test_export_model_writes_a_dynamic_sml_that_matches_torch(tmp_path, capsys):
    from visynth.training.sml import load_checkpoint

    ckpt = checkpoint(tmp_path / "sml.ckpt")
    r = run_in_process(capsys, "export-model", ckpt, "--out", tmp_path / "sml.onnx", "--threads", "1")
    assert r.returncode == 0, r.stderr
    assert "opset 17" in r.stdout and "max relative error" in r.stdout
    meta = read_metadata(tmp_path / "sml.onnx")
    assert meta["kind"] == "sml" and meta["opset"] == 17 and meta["normalization"]["ga_mean"] == 0.4
    assert meta["sml"]["inputs"] == ["ga_depth", "scaffolding"]
    s = session(tmp_path / "sml.onnx", threads=1)
    dims = {i.name: i.shape for i in s.get_inputs()}
    assert dims["inputs"][1] == 2 and all(isinstance(d, str) for k in dims for d in np.array(dims[k])[[0, 2, 3]])
    model = load_checkpoint(ckpt)
    rng = torch.Generator().manual_seed(1)
    for h, w in ((96, 128), (288, 384)):  # neither is the 64x64 the model was traced at
        x = torch.randn(1, 2, h, w, generator=rng)
        ga = 0.15 + 0.5 * torch.rand(1, 1, h, w, generator=rng)
        with torch.inference_mode():
            want = model(x, ga)
        got = s.run(["inverse_depth", "scales"], {"inputs": x.numpy(), "ga_inverse_depth": ga.numpy()})
        assert got[0].shape == (1, 1, h, w)
        for g, t in zip(got, want):
            assert max_relative_error(g, t.numpy()) < PARITY_RTOL
        assert not np.allclose(got[1], 1.0)  # random weights: a real scale map, not the identity


def mono_checkpoint(path: Path, **mono) -> tuple[Path, torch.nn.Module]:
    """A `visynth train-mono` checkpoint of a random MidasNet_small (the layout train-mono writes)."""
    from visynth.training.mono.network import MidasNetConfig, MidasSmall

    torch.manual_seed(0)
    config = MidasNetConfig()
    network = MidasSmall(config).eval()
    torch.save(
        {
            "state_dict": {f"model.{k}": v for k, v in network.state_dict().items()},
            "hyper_parameters": {"mono": {"network": config.to_dict(), **mono}},
        },
        path,
    )
    return path, network


def test_export_model_takes_a_train_mono_checkpoint(tmp_path, capsys):
    path, network = mono_checkpoint(tmp_path / "mono.ckpt")
    r = run_in_process(capsys, "export-model", path, "--out", tmp_path / "mono.onnx")
    assert r.returncode == 0, r.stderr
    assert read_metadata(tmp_path / "mono.onnx")["kind"] == "mono"
    x = torch.randn(1, 3, 128, 160)
    with torch.inference_mode():
        want = network(x).numpy()
    (got,) = session(tmp_path / "mono.onnx").run(["inverse_depth"], {"image": x.numpy()})
    assert got.shape == (1, 128, 160) and max_relative_error(got, want, peak=True) < PARITY_RTOL
    assert np.max(want) > 0.01  # not an all-zero map


def test_infer_with_onnx_runtime_gives_torchs_depth(frame, tmp_path, capsys):  # noqa: F811
    import json

    ckpt = checkpoint(tmp_path / "sml.ckpt")
    root = frame["root"]
    depths = {}
    for runtime in ("torch", "onnx"):
        out = tmp_path / runtime
        args = ["infer", "--checkpoint", ckpt, "--image", root / "frame.png", "--sparse", root / "sparse.png"]
        args += ["--gt-depth", root / "gt.npy", "--runtime", runtime, "--threads", "1", "--out", out]
        r = run_in_process(capsys, *args)
        assert r.returncode == 0, r.stderr
        depths[runtime] = np.load(out / "frame_depth.npy")
        result = json.loads((out / "frame_result.json").read_text())
        assert result["network"]["runtime"] == runtime
    assert max_relative_error(depths["onnx"], depths["torch"]) < PARITY_RTOL
    assert "ONNX Runtime" in r.stdout


def test_infer_runs_a_learned_mono_network_on_onnx_runtime_too(frame, tmp_path, capsys):  # noqa: F811
    """--runtime onnx in `visynth infer` runs the SML and a visynth:CKPT mono network on ONNX Runtime, and the
    metric depth is torch's."""
    import json

    ckpt = checkpoint(tmp_path / "sml.ckpt")
    mono, _ = mono_checkpoint(tmp_path / "mono.ckpt", input_bound=64)
    root = frame["root"]
    depths, labels = {}, {}
    for runtime in ("torch", "onnx"):
        out = tmp_path / runtime
        args = ["infer", "--checkpoint", ckpt, "--image", root / "frame.png", "--sparse", root / "sparse.png"]
        args += ["--mono", f"visynth:{mono}", "--runtime", runtime, "--threads", "1", "--out", out]
        r = run_in_process(capsys, *args)
        assert r.returncode == 0, r.stderr
        depths[runtime] = np.load(out / "frame_depth.npy")
        labels[runtime] = json.loads((out / "frame_result.json").read_text())["mono"]
    assert "ONNX Runtime" in labels["onnx"] and "ONNX Runtime" not in labels["torch"]
    # The mono map passes through GA (a least-squares fit) and the SML: 1e-4 of the mono network's peak stays
    # well under 1e-3 of the metric depth.
    assert max_relative_error(depths["onnx"], depths["torch"]) < 1e-3
    assert np.ptp(depths["torch"]) > 0


def test_bad_input_ends_in_one_message_and_status_2(frame, tmp_path, capsys):  # noqa: F811
    ckpt = checkpoint(tmp_path / "sml.ckpt")
    root = frame["root"]
    r = run_cli("export-model", tmp_path / "missing.ckpt", "--out", tmp_path / "m.onnx")
    assert r.returncode == 2 and "missing.ckpt: checkpoint not found" in r.stderr and "Traceback" not in r.stderr
    for args, words in (
        (["export-model", ckpt, "--out", tmp_path / "m.txt"], "ending in .onnx"),
        (["export-model", ckpt, "--out", tmp_path / "m.onnx", "--opset", "5"], "--opset 5"),
        (["export-model", root / "gt.npy", "--out", tmp_path / "m.onnx"], "gt.npy"),
        (["export-model", ckpt, "--out", tmp_path / "m.onnx", "--threads", "0"], "--threads must be a positive"),
        (
            ["infer", "--checkpoint", ckpt, "--image", root / "frame.png", "--sparse", root / "sparse.png"]
            + ["--gt-depth", root / "gt.npy", "--runtime", "tensorrt", "--out", tmp_path / "o"],
            "--runtime 'tensorrt' is unknown",
        ),
    ):
        r = run_in_process(capsys, *args)
        assert r.returncode == 2 and words in r.stderr and r.stderr.count("\n") == 1, (args, r.stderr)
    assert not Path(tmp_path / "m.onnx").exists() and not (tmp_path / "o").exists()


def test_eval_refuses_onnx_on_cuda():
    from visynth.base.errors import InputError
    from visynth.training.onnx import check_runtime

    with pytest.raises(InputError, match="--runtime onnx runs on the CPU"):
        check_runtime("onnx", "cuda")
    assert check_runtime("onnx", "cpu") == "onnx" and check_runtime("torch", "cuda") == "torch"


def test_export_graph_is_the_same_function_with_fewer_operations():
    """training.onnx.export_graph: static "same" pads, the 1x1 projection before the upsampling and folded into
    the 3x3 before it give the network's own outputs; the exported graph holds no Pad, no 1x1 Conv after a
    Resize, and the folded 3x3 convolutions."""
    import onnx
    from timm.layers.conv2d_same import Conv2dSame
    from torch import nn

    from visynth.base.errors import InputError
    from visynth.training.onnx import SML_NAMES, export_graph, onnx_bytes
    from visynth.training.sml import FeatureFusionBlock, ScaleMapLearner

    torch.manual_seed(0)
    for kernel in (3, 5):  # TF "same" on an even input: 1 extra row/column at the end (k=3), 1 + 2 (k=5)
        conv = Conv2dSame(4, 6, kernel, stride=2).eval()
        static = export_graph(nn.Sequential(conv))[0]
        x = torch.randn(1, 4, 16, 20)
        with torch.no_grad():
            assert torch.allclose(static(x), conv(x), atol=1e-6, rtol=0)
        with pytest.raises(InputError, match="not divisible by its convolution's stride"):
            static(torch.randn(1, 4, 15, 20))
    block = FeatureFusionBlock(8, 4).eval()
    nn.init.uniform_(block.out_conv.bias, 0.5, 1.0)  # a bias that matters: it must pass through the resize
    moved = export_graph(nn.Sequential(block))[0]
    x, skip = torch.randn(1, 8, 6, 10), torch.randn(1, 8, 6, 10)
    with torch.no_grad():
        assert torch.allclose(moved(x, skip), block(x, skip), atol=1e-5, rtol=0)
    assert moved.merged_conv2.weight.shape == (4, 8, 3, 3)  # the 1x1 folded into the 3x3 before it

    sml = ScaleMapLearner().eval()
    graph = onnx.load_from_string(onnx_bytes(sml, (torch.zeros(1, 2, 64, 64), torch.ones(1, 1, 64, 64)), SML_NAMES))
    ops = [node.op_type for node in graph.graph.node]
    assert "Pad" not in ops and "BatchNormalization" not in ops and ops.count("Resize") == 5
    weights = {w.name: tuple(w.dims) for w in graph.graph.initializer}
    after_resize = [
        n
        for n in graph.graph.node
        if n.op_type == "Conv" and n.input[0] in {r.output[0] for r in graph.graph.node if r.op_type == "Resize"}
    ]
    assert after_resize and all(weights[n.input[1]][2:] == (3, 3) for n in after_resize)
    shapes = [weights[n.input[1]] for n in graph.graph.node if n.op_type == "Conv"]
    for narrowing in ((256, 512, 3, 3), (128, 256, 3, 3), (64, 128, 3, 3)):  # refinenet4/3/2's folded 3x3
        assert shapes.count(narrowing) == 1
    strided = [n for n in graph.graph.node if n.op_type == "Conv" and [2, 2] in [list(a.ints) for a in n.attribute]]
    assert len(strided) == 5 and all(
        list(a.ints) in ([0, 0, 1, 1], [1, 1, 2, 2]) for n in strided for a in n.attribute if a.name == "pads"
    )


def test_onnx_runtime_waits_passively_when_torch_does(monkeypatch, tmp_path):
    import onnx
    from onnx import TensorProto, helper

    value = [helper.make_tensor_value_info(n, TensorProto.FLOAT, [1]) for n in ("a", "b")]
    graph = helper.make_graph([helper.make_node("Identity", ["a"], ["b"])], "g", [value[0]], [value[1]])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    onnx.save(model, str(tmp_path / "m.onnx"))
    monkeypatch.setenv("OMP_WAIT_POLICY", "PASSIVE")
    options = session(tmp_path / "m.onnx", threads=2).get_session_options()
    assert options.get_session_config_entry("session.intra_op.allow_spinning") == "0"
    assert options.intra_op_num_threads == 2 and options.inter_op_num_threads == 1
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    options = session(tmp_path / "m.onnx", threads=1).get_session_options()
    with pytest.raises(Exception):  # not set: ONNX Runtime's own default (spinning)
        options.get_session_config_entry("session.intra_op.allow_spinning")


def test_a_scaffolding_base_sml_takes_the_scaffolding_as_a_third_input(tmp_path, capsys):
    """scale_base "scaffolding" (training.sml): the exported graph has a `scaffolding` input, ONNX Runtime gives
    torch's outputs with it, and `visynth export-model` checks the same."""
    from test_training_sml import _randomise

    from visynth.training.onnx import OnnxSml
    from visynth.training.sml import ScaleMapLearner, save_checkpoint

    torch.manual_seed(0)
    model = _randomise(ScaleMapLearner(scale_base="scaffolding"), seed=2)
    runtime = OnnxSml(model, threads=1)
    assert runtime.names[0] == ("inputs", "ga_inverse_depth", "scaffolding")
    rng = torch.Generator().manual_seed(1)
    x, ga = torch.randn(1, 2, 96, 128, generator=rng), 0.2 + torch.rand(1, 1, 96, 128, generator=rng)
    scaffold = 0.5 + torch.rand(1, 1, 96, 128, generator=rng)
    with torch.inference_mode():
        want = model(x, ga, scaffold)
        other = model(x, ga, 2 * scaffold)
    got = runtime(x, ga, scaffold)
    for g, t in zip(got, want):
        assert max_relative_error(g.numpy(), t.numpy()) < PARITY_RTOL
    assert max_relative_error(other[1].numpy(), want[1].numpy()) > 0.5  # the scaffolding really is an input
    ckpt = save_checkpoint(model, tmp_path / "sml.ckpt")
    r = run_in_process(capsys, "export-model", ckpt, "--out", tmp_path / "sml.onnx", "--threads", "1")
    assert r.returncode == 0, r.stderr
    assert [i.name for i in session(tmp_path / "sml.onnx", threads=1).get_inputs()][-1] == "scaffolding"
