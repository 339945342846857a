"""training.trainer: overfitting, 2-process CPU DDP, resume, configs, and clean errors (CPU only, tiny inputs)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

import visynth.cli
from tests.helpers import generated
from visynth.base.errors import InputError
from visynth.training.sml import ScaleMapLearner, load_checkpoint, read_checkpoint, save_checkpoint
from visynth.training.trainer import (
    LossModule,
    OptimConfig,
    TrainerConfig,
    load_config,
    resolve_precision,
    run_training,
)

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "training" / "configs"


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    # Two cores shared with other test processes: one intra-op thread avoids OpenMP oversubscription.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    return generated(tmp_path_factory.mktemp("seq") / "seq", frames=4, width=64, height=48, sparse=("uniform:50:gt",))


def tiny_config(sequence: Path, work: Path, **sections) -> dict:
    config = {
        "seed": 0,
        "data": {
            "train": {"kind": "visynth", "root": str(sequence), "sparse": "uniform_50_gt"},
            # A stand-in whose errors are a smooth scale field only: the part a short run can learn exactly.
            "mono": {
                "name": "simulated",
                "options": {"noise": 0.0, "frame_noise": 0.0, "edge_blur_px": 0.0, "object_push": 0.0},
            },
            "cache_dir": str(work / "cache"),
            "train_size": [32, 64],
            "augment": False,
            "batch_size": 4,
            "num_workers": 0,
        },
        "model": {"depth_range": [0.1, 80.0]},
        "optim": {"lr": 1.0e-3, "step_epochs": 1000},
        "checkpoint": {"every_n_epochs": None, "every_n_train_steps": 40},
        "trainer": {
            "out_dir": str(work / "run"),
            "max_steps": 40,
            "max_epochs": -1,
            "accelerator": "cpu",
            "devices": 1,
            "log_every_n_steps": 1,
            "progress_bar": False,
            "num_sanity_val_steps": 0,
        },
    }
    for section, values in sections.items():
        config[section] = {**config.get(section, {}), **values} if isinstance(values, dict) else values
    return config


def write_config(path: Path, config: dict) -> Path:
    path.write_text(yaml.safe_dump(config))
    return path


def visynth_train(path: Path, *flags: str, timeout: int) -> subprocess.CompletedProcess:
    """``visynth train --config PATH [FLAGS]`` as a user runs it: its own process, one torch thread, no launcher's
    rank variables inherited."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    for key in ("LOCAL_RANK", "RANK", "WORLD_SIZE", "MASTER_PORT"):
        env.pop(key, None)
    return subprocess.run(
        [sys.executable, "-m", "visynth", "train", "--config", str(path), *flags],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def step_losses(log_dir: Path) -> list[float]:
    with open(log_dir / "metrics.csv") as f:
        return [float(r["train/loss_step"]) for r in csv.DictReader(f) if r.get("train/loss_step")]


@pytest.fixture(scope="module")
def trained(sequence, tmp_path_factory):
    work = tmp_path_factory.mktemp("overfit")
    # 60 steps: the loss falls smoothly, 9.5x by step 40 and 15x by step 60 on the default indoor sequence.
    config = tiny_config(sequence, work, trainer={"max_steps": 60}, checkpoint={"every_n_train_steps": 60})
    path = write_config(work / "tiny.yaml", config)
    result = run_training(load_config(path))
    return work, path, result


def test_overfitting_four_samples_lowers_the_loss_tenfold(trained):
    _, _, result = trained
    losses = step_losses(result.log_dir)
    assert len(losses) == 60 and result.global_step == 60
    assert losses[-1] <= losses[0] / 10, (losses[0], losses[-1])


def test_a_reused_cache_reports_itself_unless_the_caller_did(trained, capsys):
    _, path, _ = trained
    capsys.readouterr()
    run_training(load_config(path), precompute_only=True)
    printed = capsys.readouterr().out
    assert "(reused)" in printed and "normalisation (train split)" in printed
    run_training(load_config(path), precompute_only=True, report=False)  # the demo's and the study's seeds
    assert capsys.readouterr().out == ""


def test_checkpoint_is_in_the_official_layout_with_statistics(trained):
    _, _, result = trained
    assert len(result.checkpoints) == 1
    path = result.checkpoints[0]
    model = load_checkpoint(path)  # strict: only model.* keys, all present
    assert model.in_channels == 2 and model.depth_range == (0.1, 80.0)
    checkpoint = read_checkpoint(path)
    assert all(k.startswith("model.") for k in checkpoint["state_dict"])
    norm = checkpoint["hyper_parameters"]["normalization"]
    assert norm["ga_std"] > 0 and norm["scaffold_std"] > 0
    assert checkpoint["hyper_parameters"]["data"]["mono_is_stand_in"] is True
    assert checkpoint["hyper_parameters"]["optim"]["weight_decay"] == 1e-3
    # The scale the network learned at, which eval and infer run it at by default (training.inputs.NetworkSize).
    config = load_config(trained[1])
    assert checkpoint["hyper_parameters"]["data"]["train_size"] == list(config.data.train_size)


def test_resume_continues_the_step_and_epoch_count(trained, sequence, tmp_path):
    work, _, result = trained
    first = read_checkpoint(result.checkpoints[0])
    assert (first["epoch"], first["global_step"]) == (59, 60)
    config = tiny_config(
        sequence,
        work,
        trainer={"out_dir": str(tmp_path / "resumed"), "max_steps": 63},
        checkpoint={"every_n_train_steps": 63},
    )
    path = write_config(tmp_path / "resume.yaml", config)
    resumed = run_training(load_config(path), resume=result.checkpoints[0])
    assert resumed.global_step == 63
    saved = read_checkpoint(resumed.checkpoints[0])
    assert (saved["epoch"], saved["global_step"]) == (62, 63)
    # The weights and optimiser state came back: training goes on from the low loss, not from scratch.
    before, after = step_losses(result.log_dir), step_losses(resumed.log_dir)
    assert len(after) == 3 and max(after) < before[0] / 5


def test_two_process_cpu_ddp_trains_and_saves_one_checkpoint(sequence, tmp_path):
    config = tiny_config(
        sequence,
        tmp_path,
        data={
            "train": {"kind": "visynth", "root": str(sequence), "sparse": "uniform_50_gt", "max_frames": 2},
            "train_size": [32, 64],
            "batch_size": 1,
        },
        trainer={"strategy": "ddp", "ddp_backend": "gloo", "devices": 2, "max_steps": 2},
        checkpoint={"every_n_train_steps": 2},
    )
    done = visynth_train(write_config(tmp_path / "ddp.yaml", config), timeout=480)
    assert done.returncode == 0, done.stderr[-3000:]
    checkpoints = list((tmp_path / "run" / "checkpoints").glob("*.ckpt"))
    assert len(checkpoints) == 1, checkpoints
    assert read_checkpoint(checkpoints[0])["global_step"] == 2  # steps count per process: 2 with 2 ranks
    load_checkpoint(checkpoints[0])
    assert "trained to epoch" in done.stdout and done.stdout.count("checkpoint:") == 1  # printed by rank 0 only


def native_threads() -> list[str]:
    """The names of this process's OS threads (C++ ones included, which threading.enumerate does not see)."""
    return [Path(f"/proc/self/task/{t}/comm").read_text().strip() for t in os.listdir("/proc/self/task")]


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads the threads from Linux's /proc")
def test_a_ddp_fit_leaves_no_process_group_or_gloo_thread_behind(sequence, tmp_path):
    # The cause of the DDP flake: a gloo group left to the interpreter's exit keeps its C++ threads
    # (pt_gloo_runloop, gloo_tcp_loop; rank 0's TCPStore server pt_tcpstore_uv), which static destruction meets:
    # "terminate called without an active exception". One rank in this process (Lightning launches none).
    config = tiny_config(
        sequence,
        tmp_path,
        data={"train": {"kind": "visynth", "root": str(sequence), "sparse": "uniform_50_gt", "max_frames": 2}},
        trainer={"strategy": "ddp", "ddp_backend": "gloo", "devices": 1, "max_steps": 2},
        checkpoint={"every_n_train_steps": 2},
    )
    result = run_training(load_config(write_config(tmp_path / "ddp1.yaml", config)))
    assert result.global_step == 2 and len(result.checkpoints) == 1
    assert not torch.distributed.is_initialized()
    left = [n for n in native_threads() if n.startswith(("pt_gloo", "gloo", "pt_tcpstore"))]
    assert left == [], left


def test_a_weights_only_checkpoint_evaluates_and_refuses_to_resume(sequence, tmp_path):
    """checkpoint.save_weights_only: no optimiser state, but the network and its record, so it loads for eval;
    --resume refuses it in one message naming the setting that starts from its weights."""
    config = tiny_config(
        sequence,
        tmp_path,
        trainer={"max_steps": 2},
        checkpoint={"every_n_train_steps": 2, "save_weights_only": True},
    )
    path = write_config(tmp_path / "weights.yaml", config)
    (checkpoint,) = run_training(load_config(path)).checkpoints
    saved = read_checkpoint(checkpoint)
    assert "optimizer_states" not in saved and saved["global_step"] == 2
    assert saved["hyper_parameters"]["normalization"] and saved["hyper_parameters"]["data"]["mono_is_stand_in"]
    load_checkpoint(checkpoint)  # strict: every network key present
    with pytest.raises(InputError, match="not a Lightning training checkpoint.*optimizer_states.*init_checkpoint"):
        run_training(load_config(path), resume=checkpoint)
    bad = tiny_config(sequence, tmp_path, checkpoint={"save_weights_only": "yes"})
    with pytest.raises(InputError, match="checkpoint.save_weights_only: expected true or false, got 'yes'"):
        load_config(write_config(tmp_path / "bad.yaml", bad))


def test_paper_configs_hold_the_paper_settings():
    tartanair, void, tiny = (load_config(CONFIGS / f"{n}.yaml") for n in ("tartanair", "void", "tiny"))
    for config in (tartanair, void):
        assert config.optim.betas == (0.9, 0.999) and config.optim.weight_decay == 1e-3
        assert config.optim.gamma == 0.5 and config.trainer.max_epochs == 20
        assert config.data.train_size == (384, 384) and config.trainer.strategy == "ddp"
        assert config.optim.gradient_weight == 0.5 and config.optim.gradient_scales == 3
        assert config.trainer.precision == "auto"
    assert (tartanair.optim.lr, tartanair.optim.step_epochs) == (5e-4, 5)
    assert (void.optim.lr, void.optim.step_epochs) == (3e-4, 8)
    assert tartanair.model.depth_range == (0.1, 80.0) and void.model.depth_range == (0.1, 8.0)
    assert tartanair.data.valid_range == (0.2, 50.0) and void.data.valid_range == (0.2, 5.0)
    assert tiny.data.train.kind == "visynth" and tiny.trainer.accelerator == "cpu"


def test_mixed_precision_only_with_cuda():
    auto = resolve_precision(TrainerConfig(), "cfg")
    assert auto == ("16-mixed" if torch.cuda.is_available() else "32-true")
    assert resolve_precision(TrainerConfig(accelerator="cpu"), "cfg") == "32-true"
    if not torch.cuda.is_available():
        with pytest.raises(InputError, match="needs a CUDA GPU"):
            resolve_precision(TrainerConfig(precision="16-mixed"), "cfg")


def test_bad_configs_and_checkpoints_are_clear_errors(sequence, tmp_path, capsys):
    bad = tiny_config(sequence, tmp_path)
    bad["optim"]["learning_rate"] = 1.0
    path = write_config(tmp_path / "bad.yaml", bad)
    with pytest.raises(InputError, match=r"bad\.yaml: optim: unknown key\(s\) \['learning_rate'\]"):
        load_config(path)
    assert visynth.cli.main(["train", "--config", str(path)]) == 2
    assert "learning_rate" in capsys.readouterr().err

    good = write_config(tmp_path / "good.yaml", tiny_config(sequence, tmp_path))
    foreign = tmp_path / "foreign.ckpt"
    state = {f"model.{k}": v for k, v in ScaleMapLearner(depth_range=(0.1, 80.0)).state_dict().items()}
    state["model.scratch.refinenet5.out_conv.weight"] = torch.zeros(1)
    torch.save({"state_dict": state, "epoch": 0, "global_step": 0, "loops": {}, "optimizer_states": []}, foreign)
    assert visynth.cli.main(["train", "--config", str(good), "--resume", str(foreign)]) == 2
    assert "foreign key(s): model.scratch.refinenet5.out_conv.weight" in capsys.readouterr().err

    weights_only = save_checkpoint(ScaleMapLearner(depth_range=(0.1, 80.0)), tmp_path / "weights.ckpt")
    with pytest.raises(InputError, match="not a Lightning training checkpoint.*init_checkpoint"):
        run_training(load_config(good), resume=weights_only)

    missing_data = tiny_config(sequence, tmp_path)
    missing_data["data"]["train"]["root"] = str(tmp_path / "no_such_dataset")
    with pytest.raises(InputError, match="no_such_dataset: not found"):
        run_training(load_config(write_config(tmp_path / "missing.yaml", missing_data)))


def test_the_command_exits_2_without_a_traceback(tmp_path):
    done = visynth_train(tmp_path / "absent.yaml", timeout=240)
    assert done.returncode == 2
    assert "absent.yaml: config file not found" in done.stderr and "Traceback" not in done.stderr


def test_onecycle_schedule_warms_up_to_the_learning_rate_then_anneals():
    from types import SimpleNamespace

    class Tiny(LossModule):
        def __init__(self, optim):
            super().__init__()
            self.model, self.optim = torch.nn.Linear(2, 1), optim

    module = Tiny(OptimConfig(lr=2e-3, schedule="onecycle", warmup=0.2))
    module._trainer = SimpleNamespace(estimated_stepping_batches=50)
    setup = module.configure_optimizers()
    optimizer, scheduler = setup["optimizer"], setup["lr_scheduler"]["scheduler"]
    assert setup["lr_scheduler"]["interval"] == "step"
    rates = []
    for _ in range(50):
        rates.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        scheduler.step()
    assert rates[0] < 0.1 * 2e-3 and rates[-1] < 0.01 * 2e-3
    peak = int(np.argmax(rates))
    assert peak == pytest.approx(10, abs=1) and max(rates) == pytest.approx(2e-3, rel=0.01)
    rising, falling = np.diff(rates[: peak + 1]), np.diff(rates[peak:])
    assert np.all(rising > 0) and np.all(falling < 0)

    module._trainer = SimpleNamespace(estimated_stepping_batches=float("inf"))
    with pytest.raises(InputError, match="onecycle needs a finite run"):
        module.configure_optimizers()
    with pytest.raises(InputError, match="optim.schedule: expected one of"):
        OptimConfig(schedule="cosine-ish")
    with pytest.raises(InputError, match="optim.warmup"):
        OptimConfig(warmup=1.5)


def test_scale_base_and_scaffold_options_are_validated_and_recorded(tmp_path):
    """model.scale_base names what the scales multiply (training.sml); a fine-tune keeps its checkpoint's base."""
    from visynth.training.trainer import ModelConfig, build_network

    with pytest.raises(InputError, match="model.scale_base: unknown 'gt'; expected one of ga, scaffolding"):
        ModelConfig(scale_base="gt")
    assert build_network(ModelConfig(scale_base="scaffolding")).scale_base == "scaffolding"
    official = save_checkpoint(ScaleMapLearner(depth_range=(0.1, 80.0)), tmp_path / "ga.ckpt")
    assert build_network(ModelConfig(init_checkpoint=str(official))).scale_base == "ga"
    with pytest.raises(InputError, match="scale base ga; the config asks for .* scale base scaffolding"):
        build_network(ModelConfig(init_checkpoint=str(official), scale_base="scaffolding"))
    # scaffold_reach is an input setting, recorded on the network; a fine-tune may set its own
    for bad in (-0.1, float("nan"), True, "far"):
        with pytest.raises(InputError, match="model.scaffold_reach: expected a number >= 0"):
            ModelConfig(scaffold_reach=bad)
    assert build_network(ModelConfig(init_checkpoint=str(official), scaffold_reach=0.5)).scaffold_reach == 0.5
    assert (
        load_checkpoint(
            save_checkpoint(build_network(ModelConfig(scaffold_reach=0.25)), tmp_path / "r.ckpt")
        ).scaffold_reach
        == 0.25
    )
    # and so is scaffold_neighbours (training.scaffold.robust_knots)
    for bad in (0, 2.5, True):
        with pytest.raises(InputError, match="model.scaffold_neighbours: expected an integer >= 1"):
            ModelConfig(scaffold_neighbours=bad)
    assert build_network(ModelConfig(init_checkpoint=str(official), scaffold_neighbours=7)).scaffold_neighbours == 7
    saved = save_checkpoint(build_network(ModelConfig(scaffold_neighbours=5)), tmp_path / "n.ckpt")
    assert load_checkpoint(saved).scaffold_neighbours == 5 and load_checkpoint(official).scaffold_neighbours == 1


def test_quiet_training_prints_no_progress_bar_or_model_summary(sequence, tmp_path):
    # The same run with the config's progress bar on, as a user runs it: it draws the bar, the model summary and
    # Lightning's start-up lines; --quiet draws none of them and still prints what the run left behind.
    outputs = {}
    for flag in ([], ["--quiet"]):
        work = tmp_path / ("quiet" if flag else "loud")
        config = tiny_config(sequence, work, trainer={"max_steps": 2, "progress_bar": True})
        config["checkpoint"] = {"every_n_epochs": None, "every_n_train_steps": 2}
        done = visynth_train(write_config(tmp_path / f"{work.name}.yaml", config), *flag, timeout=300)
        assert done.returncode == 0, done.stderr[-3000:]
        outputs[bool(flag)] = (done.stdout, done.stdout + done.stderr)
    for text in ("Epoch 0", "Trainable params", "GPU available"):
        assert text in outputs[False][1] and text not in outputs[True][1], text
    quiet_stdout = outputs[True][0]
    assert "trained to epoch" in quiet_stdout and ", step 2" in quiet_stdout and "checkpoint:" in quiet_stdout
