"""MiDaS-small weights and `visynth train-mono` checkpoints on disk: the official plain state dict, MiDaS's
training-checkpoint layout (marked when trained here), Lightning checkpoints (the network under ``model.``), and
the trivial baseline image a train-mono checkpoint carries."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from visynth.base.errors import InputError
from visynth.base.io import atomic_path
from visynth.training import sml
from visynth.training.mono.network import MIDAS_SMALL_FILE, MidasNetConfig, MidasSmall, midas_small_network

BASELINE_KEY = "mono_baseline"  # checkpoint entry: the training set's mean inverse-depth image (H x W)
TRAINED_HERE_KEY = "visynth"  # in a weights file: where the network was trained (not the released weights)


def save_midas_small(network, path: str | Path, trained_by: dict | None = None) -> Path:
    """Write a MiDaS small network as the official .pt file's plain state dict; or, for a network trained here
    (``trained_by``: its provenance), in MiDaS's own training-checkpoint layout ``{"model", "optimizer"}``
    plus ``"visynth": trained_by``, which MiDaS's loader reads the same way and which tells these weights
    apart from the released ones."""
    path = Path(path)
    state = network.state_dict()
    with atomic_path(path) as tmp:
        torch.save(
            state if trained_by is None else {"model": state, "optimizer": {}, TRAINED_HERE_KEY: trained_by}, tmp
        )
    return path


def train_mono_state(state: dict) -> dict | None:
    """The network state of a `visynth train-mono` checkpoint (Lightning, `model.`-prefixed), else None."""
    inner = state.get("state_dict") if isinstance(state, dict) else None
    if isinstance(inner, dict) and inner and all(k.startswith(sml.CHECKPOINT_PREFIX) for k in inner):
        return {k[len(sml.CHECKPOINT_PREFIX) :]: v for k, v in inner.items()}
    return None


def load_midas_small(path: str | Path):
    """The official `midas_v21_small_256.pt` (or a file save_midas_small or `visynth train-mono` wrote with the
    official architecture), strictly, in eval mode."""
    return load_midas_small_and_origin(path)[0]


def load_midas_small_and_origin(path: str | Path):
    """(network in eval mode, trained here): the second is True for a `visynth train-mono` checkpoint or a
    file save_midas_small marked as trained here."""
    path = Path(path)
    if path.suffix == ".ckpt":
        checkpoint = sml.read_checkpoint(path)
    else:
        checkpoint = sml.read_weights_file(path, f"MiDaS v2.1 small weights ({MIDAS_SMALL_FILE})")
    state = train_mono_state(checkpoint)
    trained_here = state is not None
    if state is None:
        state = checkpoint
        if isinstance(state, dict) and "optimizer" in state and "model" in state:  # MiDaS training checkpoints
            trained_here = TRAINED_HERE_KEY in state
            state = state["model"]
    network = midas_small_network()
    sml.load_state_strict(network, state, path, "MiDaS v2.1 small network")
    return network.eval(), trained_here


def load_visynth_mono(path: str | Path) -> tuple[MidasSmall, dict]:
    """A `visynth train-mono` checkpoint (any encoder) -> (network in eval mode, its hyper_parameters["mono"])."""
    path = Path(path)
    checkpoint = sml.read_checkpoint(path)
    state = train_mono_state(checkpoint)
    saved = (checkpoint.get("hyper_parameters") or {}).get("mono") if isinstance(checkpoint, dict) else None
    if state is None or not isinstance(saved, dict) or not isinstance(saved.get("network"), dict):
        raise InputError(
            f"{path}: not a `visynth train-mono` checkpoint (no 'model.*' state_dict with "
            "hyper_parameters['mono']['network']); for MiDaS weights use midas_small:FILE"
        )
    try:
        config = MidasNetConfig(**saved["network"])
    except TypeError as error:
        raise InputError(f"{path}: bad network settings {saved['network']!r}: {error}") from None
    network = MidasSmall(config)
    sml.load_state_strict(network, state, path, f"MidasNet_small ({config.encoder}, {config.features} features)")
    return network.eval(), saved


def init_from(network: MidasSmall, path: Path) -> None:
    """Start from a MiDaS-small file or a train-mono checkpoint of the same architecture (strict)."""
    raw = sml.read_checkpoint(path) if path.suffix == ".ckpt" else sml.read_weights_file(path, "MiDaS-small weights")
    state = train_mono_state(raw) or raw
    sml.load_state_strict(network, state, path, f"MidasNet_small ({network.config.encoder})")


def read_baseline(path: str | os.PathLike) -> np.ndarray | None:
    """The trivial baseline image a train-mono checkpoint carries (None if it has none)."""
    checkpoint = sml.read_checkpoint(path)
    value = checkpoint.get(BASELINE_KEY)
    return value.numpy().astype(np.float32) if torch.is_tensor(value) else None
