"""sim.sequence as the one owner of a sequence folder: meta.json updates, clearing, the frame writer; and the
command-line behaviour that rests on it (imu synth keeps the recorded rig, impossible image sizes)."""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import shutil
import time

import numpy as np
import pytest

from visynth.base.config import config_keys
from visynth.base.errors import InputError
from visynth.base.io import TEMP_MARK, atomic_write, temp_path
from visynth.cli import build_parser, main
from visynth.sim.generate import GenerateConfig, generate
from visynth.sim.render import mujoco_backend
from visynth.sim.render.base import RenderedFrame
from visynth.sim.render.mujoco_backend import max_image_side
from visynth.sim.sequence.codec import encode_png, write_png
from visynth.sim.sequence.layout import depth_path, seg_path
from visynth.sim.sequence.meta import read_meta, update_meta, write_meta
from visynth.sim.sequence.writer import FrameWriter, clear_sequence, frame_done

SMALL = dict(frames=4, width=40, height=30, fps=10.0, quality="fast")


@pytest.fixture(scope="module")
def seq_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("seq") / "s"
    generate(GenerateConfig(preset="indoor", seed=2, imu="euroc", imu_time_shift=0.0035, **SMALL), out, progress=False)
    return out


def _add_entries(seq, who: str, n: int) -> None:
    for k in range(n):
        update_meta(seq, lambda m, k=k: m.setdefault("log", []).append(f"{who}{k}"))


def test_update_meta_is_one_locked_read_modify_write(tmp_path):
    write_meta(tmp_path, {"status": "in_progress", "a": 1})
    meta = update_meta(tmp_path, lambda m: m.update(b=2), status="complete")
    assert meta == {"status": "complete", "a": 1, "b": 2} == read_meta(tmp_path)
    # Two processes appending at once: the lock means neither loses the other's entries.
    ctx = multiprocessing.get_context("fork")
    procs = [ctx.Process(target=_add_entries, args=(tmp_path, who, 25)) for who in "xy"]
    for p in procs:
        p.start()
    for p in procs:
        p.join()
        assert p.exitcode == 0
    log = read_meta(tmp_path)["log"]
    assert sorted(log) == sorted(f"{w}{k}" for w in "xy" for k in range(25))
    assert not list(tmp_path.glob(f"*{TEMP_MARK}*"))
    with pytest.raises(InputError, match="does not exist"):
        update_meta(tmp_path / "nothing", status="complete")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no meta.json"):
        update_meta(tmp_path / "empty", status="complete")


def _write_many(path, byte: bytes, times: int) -> None:
    for _ in range(times):
        atomic_write(path, byte * 1_000_000)


def test_two_processes_writing_one_file_each_rename_a_whole_file_of_their_own(tmp_path):
    """Two jobs that make the same file (two trainings filling one cache) write under their own temporary
    names: neither renames the other's half-written bytes or loses its own file mid-rename."""
    target = tmp_path / "cache.h5"
    ctx = multiprocessing.get_context("fork")
    procs = [ctx.Process(target=_write_many, args=(target, b, 30)) for b in (b"x", b"y")]
    for p in procs:
        p.start()
    for p in procs:
        p.join()
        assert p.exitcode == 0
    data = target.read_bytes()
    assert len(data) == 1_000_000 and data.count(data[:1]) == len(data)
    assert not list(tmp_path.glob(f"*{TEMP_MARK}*"))
    # The next writer there removes a dead process's leftover, never a live one's.
    dead = ctx.Process(target=os.getpid)
    dead.start()
    dead.join()
    leftover, live = (target.with_name(f".cache{TEMP_MARK}-{pid}.h5") for pid in (dead.pid, os.getppid()))
    leftover.write_bytes(b"half"), live.write_bytes(b"being written")
    _write_many(target, b"z", 1)
    assert not leftover.exists() and live.read_bytes() == b"being written"


def test_clear_removes_the_layout_and_leftovers_but_not_a_users_files(seq_dir, tmp_path):
    d = tmp_path / "s"
    shutil.copytree(seq_dir, d)
    (d / "notes.txt").write_text("mine")
    temp_path(d / "imu" / "imu0.csv").write_text("half")  # a killed writer's leftover
    clear_sequence(d)
    assert sorted(p.name for p in d.iterdir()) == ["notes.txt"]


def test_frame_writer_writes_each_frame_and_raises_a_failed_write(tmp_path):
    rng = np.random.default_rng(0)
    frames = [
        RenderedFrame(
            rng.integers(0, 255, (6, 8, 3), dtype=np.uint8),
            rng.random((6, 8), np.float32),
            rng.integers(0, 9, (6, 8), dtype=np.int32),
        )
        for _ in range(7)
    ]
    with FrameWriter(tmp_path, max_pending=2) as w:
        for i, f in enumerate(frames):
            w.put(i, f)
    for i, f in enumerate(frames):
        assert frame_done(tmp_path, i)
        assert np.array_equal(np.load(depth_path(tmp_path, i)), f.depth)
        assert np.array_equal(np.load(seg_path(tmp_path, i)), f.instance)
    bad = RenderedFrame(np.zeros((6, 8, 3), np.uint8), np.zeros((6, 8), np.float32), None)  # no instance ids
    w = FrameWriter(tmp_path / "b")
    w.put(0, bad)
    with pytest.raises(ValueError):
        w.close()
    assert not frame_done(tmp_path / "b", 0) and not list((tmp_path / "b").rglob(f"*{TEMP_MARK}*"))


@pytest.mark.skipif(not hasattr(os, "setpriority"), reason="per-thread nice values are Linux's")
def test_frame_writer_runs_below_the_render_threads_priority(tmp_path):
    """The writer takes only the CPU the renderer leaves: its thread is 10 nice steps below the caller's."""
    frame = RenderedFrame(np.zeros((4, 4, 3), np.uint8), np.ones((4, 4), np.float32), np.ones((4, 4), np.int32))
    with FrameWriter(tmp_path) as w:
        w.put(0, frame)
        deadline = time.monotonic() + 30
        while not frame_done(tmp_path, 0):  # one frame written: the thread has set its priority
            assert time.monotonic() < deadline
            time.sleep(0.01)
        writer = os.getpriority(os.PRIO_PROCESS, w._thread.native_id)
    assert writer == min(19, os.getpriority(os.PRIO_PROCESS, 0) + 10)


@pytest.mark.parametrize(
    "shape, dtype", [((37, 53, 3), np.uint8), ((1, 1, 3), np.uint8), ((29, 31), np.uint8), ((17, 64), np.uint16)]
)
def test_png_encoder_round_trips_through_libpng_and_pillow(tmp_path, shape, dtype):
    """Our PNG encoder (SUB filter + libdeflate) is read back exactly by libpng (OpenCV) and Pillow, both of
    which check every chunk's CRC; 16-bit samples are big-endian, as the PNG spec says."""
    import cv2
    from PIL import Image

    rng = np.random.default_rng(7)
    image = rng.integers(0, np.iinfo(dtype).max + 1, shape, dtype=dtype)
    image[: shape[0] // 2] = image[0]  # repeated rows and runs, as in rendered frames, besides noise
    path = tmp_path / "a.png"
    write_png(path, image)
    back = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert back.dtype == dtype and np.array_equal(back[..., ::-1] if image.ndim == 3 else back, image)
    assert np.array_equal(np.asarray(Image.open(path)), image)
    corrupt = bytearray(path.read_bytes())
    corrupt[45] ^= 0xFF  # a byte inside IDAT: the CRC no longer matches
    path.write_bytes(bytes(corrupt))
    assert cv2.imread(str(path), cv2.IMREAD_UNCHANGED) is None


def test_png_encoder_gives_the_same_bytes_for_the_same_image():
    """A dataset's checksums repeat only if the encoder is a pure function of the image: encoding others in
    between (which leaves the compressor's memory dirty) must not change the bytes (ISA-L's level 1 did, on
    some CPUs)."""
    rng = np.random.default_rng(3)
    image = rng.integers(0, 40, (120, 160, 3), dtype=np.uint8)
    image[40:80] = image[40]
    first = encode_png(image)
    for _ in range(5):
        encode_png(rng.integers(0, 256, (480, 640, 3), dtype=np.uint8))
    assert encode_png(image) == first


def test_imu_synth_keeps_the_recorded_time_shift(seq_dir, tmp_path, capsys):
    d = tmp_path / "s"
    shutil.copytree(seq_dir, d)
    assert main(["imu", "synth", str(d), "--preset", "d455", "--rate", "100"]) == 0
    meta = json.loads((d / "meta.json").read_text())
    assert meta["imu"]["timeshift_cam_imu"] == 0.0035 and meta["imu"]["preset"] == "d455"
    assert meta["imu"]["T_cam_imu"] == json.loads((seq_dir / "meta.json").read_text())["imu"]["T_cam_imu"]
    assert main(["imu", "synth", str(d), "--preset", "d455", "--rate", "100", "--time-shift", "0"]) == 0
    assert json.loads((d / "meta.json").read_text())["imu"]["timeshift_cam_imu"] == 0.0


def test_generate_flags_are_config_keys():
    """The command line's keys come from GenerateConfig: every flag of `generate` that is not about where or
    how to run names a config key."""
    sub = next(a for a in build_parser()._actions if a.dest == "command").choices["generate"]
    dests = {a.dest for a in sub._actions} - {"help", "config", "out", "overwrite", "quiet"}
    assert dests <= set(config_keys(GenerateConfig)), dests - set(config_keys(GenerateConfig))


def test_image_beyond_the_gl_framebuffer_is_refused_before_any_write(tmp_path, capsys):
    limit = max_image_side("egl")
    assert limit >= 4096  # any GL 3 implementation; llvmpipe says 16384
    out = tmp_path / "o"
    assert (
        main(["generate", "--frames", "1", "--width", str(limit + 1), "--height", "100", "--quiet", "--out", str(out)])
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert "framebuffer" in err and str(limit) in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_triton_preload_failure_is_logged(monkeypatch, caplog):
    import importlib
    import importlib.util

    def broken(name):
        raise ImportError("libtriton.so: cannot open shared object file")

    monkeypatch.setattr(importlib.util, "find_spec", lambda name: object())
    monkeypatch.setattr(importlib, "import_module", broken)
    with caplog.at_level(logging.WARNING, logger="visynth.sim.render.mujoco_backend"):
        mujoco_backend._load_triton_before_mesa()
    assert "libtriton.so" in caplog.text and "may crash" in caplog.text
