"""A built dataset's ``keep_every``: training and evaluation read every k-th frame, while a tracker (and the VIO)
run along every frame of the sequence."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import generated

from visynth.base.errors import InputError
from visynth.sim.dataset.config import DatasetConfig
from visynth.sim.dataset.manifest import Manifest
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.sparsify import SparsifySpec, iter_sparsify
from visynth.training.sources import SourceConfig, frame_groups, keep_every, open_source, sequence_seed


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """DIR/train/room/seq: one 9-frame sequence (64x48) in a dataset whose manifest keeps every 3rd frame."""
    root = tmp_path_factory.mktemp("kept")
    generated(root / "train" / "room" / "seq", frames=9, width=64, height=48, seed=2, sparse=("vins:20:gt",))
    Manifest({"keep_every": 3}, "x", {"train": ["room"]}).save(root)
    return root


def test_a_dataset_keeps_every_kth_frame_and_a_plain_folder_every_frame(dataset, tmp_path):
    seq = dataset / "train" / "room" / "seq"
    assert keep_every(seq) == 3
    (group,) = frame_groups("visynth", dataset, "train", stored="vins_20_gt")
    assert (group.length, group.every) == (3, 3) and len(group.poses) == 9
    assert [f.sample.name for f in group.frames()] == [f"train/room/seq/{i:06d}" for i in (0, 3, 6)]
    assert len(list(group.all_frames())) == 9
    outside = generated(tmp_path / "alone", frames=4, width=64, height=48, seed=2)
    assert keep_every(outside) == 1


def test_a_tracked_recipe_runs_on_every_frame_and_emits_the_kept_ones(dataset):
    source = open_source(SourceConfig("visynth", str(dataset), split="train", sparse="vins:20:gt"), seed=5)
    kept = list(source)
    assert len(source) == len(kept) == 3
    # The same points as the tracker run along all 9 frames gives at frames 0, 3 and 6 (a tracker run on the
    # kept frames alone would see a 3x larger motion between them, and other tracks).
    seq = load_sequence(dataset / "train" / "room" / "seq")
    (group,) = frame_groups("visynth", dataset, "train")
    spec = SparsifySpec("vins", 20, "gt", sequence_seed(5, group.key))
    every_frame = list(iter_sparsify((f.rgb for f in seq), (f.depth for f in seq), seq.K, seq.poses, spec))
    for frame, index in zip(kept, (0, 3, 6)):
        np.testing.assert_array_equal(frame.sample.sparse_depth_m, every_frame[index].depth)
    limited = list(open_source(SourceConfig("visynth", str(dataset), split="train", sparse="vins:20:gt", max_frames=2)))
    assert [f.sample.name for f in limited] == ["train/room/seq/000000", "train/room/seq/000003"]


def test_keep_every_is_checked_and_decides_no_file():
    config = {"families": [{"family": "indoor", "scenes": 1}]}
    assert DatasetConfig.from_dict({**config, "keep_every": 4}).keep_every == 4
    a, b = DatasetConfig.from_dict(config), DatasetConfig.from_dict({**config, "keep_every": 4})
    assert a.content_dict() == b.content_dict()  # the same files, so the same config hash
    with pytest.raises(InputError, match="keep_every"):
        DatasetConfig.from_dict({**config, "keep_every": 0})


def test_skip_frames_drops_the_warm_up_and_the_tracker_still_sees_it(dataset, tmp_path):
    """``skip_frames: 2`` with ``keep_every: 3`` keeps frames 2, 5, 8; the tracked points there are the ones the
    tracker gives when it runs from frame 0 (the skipped frames are its warm-up, not cut from its input)."""
    import shutil

    root = tmp_path / "skipped"
    shutil.copytree(dataset, root)
    Manifest({"keep_every": 3, "skip_frames": 2}, "x", {"train": ["room"]}).save(root)
    (group,) = frame_groups("visynth", root, "train")
    assert (group.length, group.first) == (3, 2)
    assert [f.sample.name for f in group.frames()] == [f"train/room/seq/{i:06d}" for i in (2, 5, 8)]
    kept = list(open_source(SourceConfig("visynth", str(root), split="train", sparse="vins:20:gt"), seed=5))
    seq = load_sequence(root / "train" / "room" / "seq")
    spec = SparsifySpec("vins", 20, "gt", sequence_seed(5, group.key))
    every_frame = list(iter_sparsify((f.rgb for f in seq), (f.depth for f in seq), seq.K, seq.poses, spec))
    assert [f.sample.name for f in kept] == [f"train/room/seq/{i:06d}" for i in (2, 5, 8)]
    for frame, index in zip(kept, (2, 5, 8)):
        np.testing.assert_array_equal(frame.sample.sparse_depth_m, every_frame[index].depth)


def test_skip_frames_is_checked_and_decides_no_file():
    config = {"families": [{"family": "indoor", "scenes": 1}], "frames": 10}
    a, b = DatasetConfig.from_dict(config), DatasetConfig.from_dict({**config, "skip_frames": 4})
    assert b.skip_frames == 4 and a.content_dict() == b.content_dict()
    for bad in (-1, 10, 1.5):
        with pytest.raises(InputError, match="skip_frames"):
            DatasetConfig.from_dict({**config, "skip_frames": bad})


def test_the_cache_key_follows_the_kept_frames(dataset, tmp_path):
    """keep_every / skip_frames decide no dataset file but do decide the cached frames: a changed manifest gives
    another cache file (not the stale one)."""
    import shutil

    from visynth.training.align import DepthRange
    from visynth.training.cache import PrecomputeSpec
    from visynth.training.mono.spec import MonoChoice

    root = tmp_path / "copy"
    shutil.copytree(dataset, root)

    def digest():
        source = SourceConfig("visynth", str(root), split="train", sparse="vins_20_gt")
        spec = PrecomputeSpec(
            (("train", source),), MonoChoice.parse("simulated"), DepthRange(0.2, 50), DepthRange(0.1, 80)
        )
        return spec.digest()

    every3 = digest()
    Manifest({"keep_every": 3, "skip_frames": 2}, "x", {"train": ["room"]}).save(root)
    skipped = digest()
    Manifest({}, "x", {"train": ["room"]}).save(root)
    assert len({every3, skipped, digest()}) == 3
