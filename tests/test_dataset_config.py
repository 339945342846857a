"""Dataset configs, presets, seeds and splits: no rendering."""

import argparse
import dataclasses

import pytest
import yaml

from visynth.base.errors import InputError
from visynth.sim.dataset import cli as dataset_cli
from visynth.sim.dataset.build import assign_splits, build, plan, scene_seed, split_sequence
from visynth.sim.dataset.config import DatasetConfig, load_config, preset_names, preset_path
from visynth.sim.generate import GenerateConfig


def write(tmp_path, d, name="c.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(d))
    return path


BASE = {
    "seed": 1,
    "frames": 3,
    "width": 32,
    "height": 24,
    "quality": "fast",
    "families": [
        {"family": "indoor", "scenes": 4, "trajectories": ["handheld", "drone"], "imu": ["euroc", "d455"]},
        {"family": "outdoor", "scenes": 3, "trajectories": ["drone"]},
    ],
}


def test_presets_are_the_real_settings():
    assert preset_names() == ["tartanair-style", "void-like"]
    t = load_config(preset_path("tartanair-style"))
    assert (t.width, t.height) == (640, 480) and t.frames >= 100 and t.quality == "default"
    m = plan(t)
    assert {r.family for r in m.sequences} == {"indoor", "outdoor"}
    assert {r.generate["trajectory"] for r in m.sequences} == {"handheld", "drone"}
    assert {r.generate["imu"] for r in m.sequences} == {"d455", "euroc"}  # a seeded choice: both are drawn
    assert all(r.generate["sparse"] == ["vins:150:gt"] for r in m.sequences)
    v = load_config(preset_path("void-like"))
    m = plan(v)
    assert (v.width, v.height, v.fps) == (640, 480, 30.0)
    assert {r.family for r in m.sequences} == {"indoor"}
    assert {r.generate["trajectory"] for r in m.sequences} == {"handheld"}
    assert {r.generate["imu"] for r in m.sequences} == {"d435i"}
    assert all(r.generate["sparse"] == ["xivo:150:vio", "xivo:500:vio", "xivo:1500:vio"] for r in m.sequences)
    assert v.keep_every == 4 and "keep_every" not in v.content_dict()  # (it decides no file)
    assert {k: len(ids) for k, ids in m.splits.items()} == {"train": 48, "test": 8}  # VOID's 48 / 8 sequences
    # every recorded GenerateConfig round-trips, so a worker rebuilds exactly what was planned
    for r in m.sequences[:3]:
        assert GenerateConfig.from_dict(r.generate).to_dict() == r.generate


def test_presets_shrink_for_tests():
    t = dataclasses.replace(load_config(preset_path("tartanair-style")), frames=3, width=32, height=24, quality="fast")
    m = plan(t)
    assert all((r.generate["width"], r.generate["frames"]) == (32, 3) for r in m.sequences)
    assert m.config_hash != plan(load_config(preset_path("tartanair-style"))).config_hash


@pytest.mark.parametrize(
    "n, fractions, expected",
    [
        (10, (0.8, 0.1, 0.1), [8, 1, 1]),
        (56, (0.86, 0.14), [48, 8]),
        (3, (0.5, 0.5), [2, 1]),
        (7, (0.8, 0.1, 0.1), [5, 1, 1]),  # remainders .6 .7 .7: the two largest get the spare scenes
        (1, (0.1, 0.9), [0, 1]),
    ],
)
def test_split_sequence(n, fractions, expected):
    splits = tuple((f"s{i}", f) for i, f in enumerate(fractions))
    dealt = split_sequence(n, splits)
    assert [dealt.count(name) for name, _ in splits] == expected


@pytest.mark.parametrize("fractions", [(0.75, 0.25), (0.875, 0.125), (0.8, 0.1, 0.1), (0.5, 0.3, 0.15, 0.05)])
def test_splits_of_a_grown_family_begin_with_the_smaller_ones(fractions):
    splits = tuple((f"s{i}", f) for i, f in enumerate(fractions))
    dealt = split_sequence(200, splits)
    for n in range(1, 201):
        assert split_sequence(n, splits) == dealt[:n]  # adding scenes moves none of the earlier ones
        assert all(abs(dealt[:n].count(name) - n * f) < 1 for name, f in splits)  # every prefix within one


def test_splits_are_by_scene_and_kept_when_a_family_grows(tmp_path):
    cfg = load_config(
        write(
            tmp_path,
            {
                **BASE,
                "families": [
                    {"family": "indoor", "scenes": 20, "trajectories": ["handheld", "orbit"]},
                    {"family": "outdoor", "scenes": 10},
                ],
            },
        )
    )
    m = plan(cfg)
    split_of = {}
    for split, ids in m.splits.items():
        for sid in ids:
            assert sid not in split_of  # a scene is in one split only
            split_of[sid] = split
    assert len(split_of) == 30
    assert all(split_of[r.scene] == r.split for r in m.sequences)  # and all its sequences with it
    per_family = {
        (f, s): sum(1 for sid, x in split_of.items() if sid.startswith(f) and x == s)
        for f in ("indoor", "outdoor")
        for s in ("train", "val", "test")
    }
    assert per_family == {
        ("indoor", "train"): 16,
        ("indoor", "val"): 2,
        ("indoor", "test"): 2,
        ("outdoor", "train"): 8,
        ("outdoor", "val"): 1,
        ("outdoor", "test"): 1,
    }
    grown = dataclasses.replace(cfg, families=(dataclasses.replace(cfg.families[0], scenes=40), cfg.families[1]))
    grown_split_of = {sid: split for split, ids in assign_splits(grown).items() for sid in ids}
    assert all(grown_split_of[sid] == split for sid, split in split_of.items())  # the smaller study's splits kept
    assert plan(cfg) == m  # a pure function of the config


def test_seeds_derive_from_the_root_seed(tmp_path):
    cfg = load_config(write(tmp_path, BASE))
    m = plan(cfg)
    seeds = {r.scene: r.seed for r in m.sequences}
    assert len(set(seeds.values())) == len(seeds) == 7  # every scene its own seed
    assert all(r.generate["seed"] == r.seed for r in m.sequences)
    # more scenes keep the earlier scenes' seeds (a dataset can grow)
    bigger = dataclasses.replace(cfg, families=(dataclasses.replace(cfg.families[0], scenes=6), cfg.families[1]))
    grown = {r.scene: r.seed for r in plan(bigger).sequences}
    assert all(grown[k] == v for k, v in seeds.items())
    assert scene_seed(2, cfg.families[0], 0) != scene_seed(1, cfg.families[0], 0)
    # one sequence per scene, trajectory type and renderer; an IMU preset chosen per sequence from the list
    indoor = [r for r in m.sequences if r.family == "indoor"]
    assert sorted({r.sequence for r in indoor}) == ["drone_mujoco", "handheld_mujoco"] and len(indoor) == 8
    assert {r.generate["imu"] for r in indoor} <= {"euroc", "d455"}
    assert {r.generate["imu"] for r in m.sequences if r.family == "outdoor"} == {None}


def test_generate_settings_pass_through(tmp_path):
    cfg = load_config(
        write(
            tmp_path,
            {
                **BASE,
                "generate": {"clearance": 0.4, "fx": 20.0},
                "families": [{**BASE["families"][0], "generate": {"clearance": 0.6}}],
            },
        )
    )
    r = plan(cfg).sequences[0]
    assert r.generate["clearance"] == 0.6 and r.generate["fx"] == 20.0  # family over top level


@pytest.mark.parametrize(
    "change, message",
    [
        ({"framez": 3}, "framez"),
        ({"splits": {"train": 0.7, "test": 0.2}}, "sum to 1"),
        ({"quality": "ultra"}, "quality"),
        ({"families": [{"family": "moon", "scenes": 1}]}, "moon"),
        ({"families": [{"family": "indoor", "scenes": 0}]}, "scenes"),
        ({"families": [{"family": "indoor", "scenes": 1, "trajectories": ["jetpack"]}]}, "jetpack"),
        ({"families": [{"family": "indoor", "scenes": 1}, {"family": "indoor", "scenes": 2}]}, "distinct `name`"),
        ({"families": [{"family": "indoor", "scenes": 1, "colour": "red"}]}, "colour"),
        ({"generate": {"seed": 3}}, "seed"),
        ({"families": [{"family": "indoor", "scenes": 1, "imu": ["nosuchimu"]}]}, "nosuchimu"),
        ({"families": [{"family": "indoor", "scenes": 1, "sparse": ["vins:lots"]}]}, "vins:lots"),
        ({"families": [{"family": "indoor", "scenes": 1, "meshes": ["no/chair.obj"]}]}, "chair.obj"),
        ({"generate": {"imu_rate": 5.0}}, "imu-rate 5.0 Hz is below the frame rate"),
    ],
)
def test_bad_configs_name_the_setting(tmp_path, change, message):
    path = write(tmp_path, {**BASE, **change})
    with pytest.raises(InputError, match=message.replace("(", r"\(")) as e:
        plan(load_config(path))
    assert len(str(e.value).splitlines()) == 1


def test_cli_arguments(tmp_path):
    parser = argparse.ArgumentParser()
    dataset_cli.register(parser.add_subparsers(dest="command"))
    with pytest.raises(SystemExit):  # --config and --preset exclude each other
        parser.parse_args(["dataset", "build", "--config", "a.yaml", "--preset", "void-like", "--out", "x"])
    path = write(tmp_path, BASE)
    for extra, message in (
        (["--executor", "spark"], "spark"),
        (["--ray-address", "auto"], "needs --executor ray"),
        (["--workers", "0"], "--workers"),
    ):
        args = parser.parse_args(
            ["dataset", "build", "--config", str(path), "--out", str(tmp_path / "o"), "--quiet", *extra]
        )
        with pytest.raises(InputError, match=message):
            args.func(args)
    args = parser.parse_args(["dataset", "build", "--preset", "nope", "--out", str(tmp_path / "o")])
    with pytest.raises(InputError, match="tartanair-style"):
        args.func(args)
    args = parser.parse_args(["dataset", "info", str(tmp_path / "nothing")])
    with pytest.raises(InputError, match="dataset folder not found"):
        args.func(args)
    (tmp_path / "empty").mkdir()
    args = parser.parse_args(["dataset", "info", str(tmp_path / "empty")])
    with pytest.raises(InputError, match="manifest.json"):
        args.func(args)


def test_foreign_out_dir_is_refused(tmp_path):
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "holiday.jpg").write_bytes(b"x")

    with pytest.raises(InputError, match="not empty"):
        build(load_config(write(tmp_path, BASE)), tmp_path / "o", progress=False)


def test_config_round_trip():
    cfg = DatasetConfig.from_dict(BASE)
    again = DatasetConfig.from_dict(cfg.to_dict())
    assert again == cfg and "attempts" not in cfg.content_dict()


def test_camera_distributions_draw_per_sequence(tmp_path):
    """hfov, resolution and realism drawn per sequence, seeded, within the ranges; a family's own wins."""
    import math

    d = {
        **BASE,
        "camera": {"hfov_deg": [55, 95], "resolution": [[64, 48], [48, 36]], "realism": {"read_noise": [0.0, 0.01]}},
    }
    d["families"] = [dict(BASE["families"][0]), {**BASE["families"][1], "camera": {"hfov_deg": 90}}]
    m = plan(load_config(write(tmp_path, d)))
    again = plan(load_config(write(tmp_path, d, "again.yaml")))
    assert [r.generate for r in m.sequences] == [r.generate for r in again.sequences]
    indoor = [r.generate for r in m.sequences if r.family == "indoor"]
    hfov = [math.degrees(2 * math.atan(g["width"] / 2 / g["fx"])) for g in indoor]
    assert all(55 - 1e-9 <= h <= 95 + 1e-9 for h in hfov) and max(hfov) - min(hfov) > 5
    assert {(g["width"], g["height"]) for g in indoor} == {(64, 48), (48, 36)}
    assert all(g["fx"] == g["fy"] and g["cx"] == g["width"] / 2 for g in indoor)
    assert (
        all(0.0 <= g["realism"]["read_noise"] <= 0.01 for g in indoor)
        and len({g["realism"]["read_noise"] for g in indoor}) > 1
    )
    outdoor = [r.generate for r in m.sequences if r.family == "outdoor"]
    assert all(math.isclose(g["fx"], g["width"] / 2) and g["width"] == 32 and g.get("realism") is None for g in outdoor)
    for bad, message in (
        ({"hfov_deg": [95, 55]}, "hfov_deg"),
        ({"resolution": [[64]]}, "resolution"),
        ({"realism": {"motion_blur_samples": [1, 3]}}, "realism"),
        ({"fov": 1}, "unknown"),
    ):
        with pytest.raises(InputError, match=message):
            load_config(write(tmp_path, {**BASE, "camera": bad}, "bad.yaml"))
