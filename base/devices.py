"""The one reading of a ``--device`` setting (a torch device), shared by every command that runs a network.

``auto`` is CUDA when torch sees a GPU, else the CPU. A name torch does not know, or a CUDA device that is not
there, is an ``InputError`` naming the setting, before any model is loaded. torch is imported only here, inside
the function: base stays importable without it.
"""

from __future__ import annotations

import torch

from visynth.base.errors import InputError


def torch_device(text: str, flag: str = "--device", allow_auto: bool = True) -> str:
    """A checked device string (``auto`` resolved): cpu, cuda, cuda:N or mps."""
    text = str(text).strip()
    if text == "auto" and allow_auto:
        return "cuda" if torch.cuda.is_available() else "cpu"
    expected = ("auto, " if allow_auto else "") + "cpu, cuda, cuda:N or mps"
    try:
        device = torch.device(text)
    except (RuntimeError, TypeError, ValueError):
        raise InputError(f"{flag} {text!r}: not a torch device; expected {expected}") from None
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            raise InputError(f"{flag} {text}: torch sees no CUDA device")
        if device.index is not None and device.index >= count:
            raise InputError(f"{flag} {text}: torch sees {count} CUDA device(s), cuda:0 to cuda:{count - 1}")
    elif device.type == "mps":
        if not torch.backends.mps.is_available():
            raise InputError(f"{flag} {text}: torch sees no MPS device")
    elif device.type != "cpu":
        raise InputError(f"{flag} {text!r}: expected {expected}")
    return text
