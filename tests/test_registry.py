"""base.registry: lazy targets, the one unknown-name message, and plug-ins added from above."""

import sys

import pytest

import visynth.cli
from visynth.base.errors import InputError
from visynth.base.registry import Registry, describe
from visynth.eval.protocols import DATASET_PROTOCOL
from visynth.sim.generate import GenerateConfig
from visynth.sim.render.base import BACKENDS
from visynth.training.sources import DATASET_KINDS, SourceConfig, default_split, frame_groups


def test_a_target_given_by_path_is_imported_on_first_use():
    sys.modules.pop("json.decoder", None)  # re-imported below by the registry, not by this test
    table = Registry("codec", {"json": "json.decoder:JSONDecoder", "plain": dict})
    assert "json.decoder" not in sys.modules
    import json.decoder

    assert table.get("json") is json.decoder.JSONDecoder and table.get("plain") is dict
    assert table.names() == ("json", "plain") and describe(table) == "json|plain"


def test_an_unknown_name_gives_the_one_message():
    table = Registry("tracker", {"vins": dict, "xivo": list})
    with pytest.raises(InputError, match=r"^unknown tracker 'orb'; expected one of vins, xivo$"):
        table.get("orb")
    assert table.check("vins") == "vins"
    with pytest.raises(InputError, match=r"^--tracker: unknown tracker 'orb'; expected one of vins, xivo$"):
        table.check("orb", "--tracker")


def test_the_renderer_back_ends_are_a_registry():
    assert isinstance(BACKENDS, Registry) and BACKENDS.names() == ("mujoco", "blender")
    with pytest.raises(InputError, match=r"^--renderer: unknown renderer 'povray'; expected one of mujoco, blender$"):
        GenerateConfig(renderer="povray")


def test_a_missing_optional_dependency_is_input_error_and_our_own_module_is_a_bug():
    table = Registry("renderer", {"povray": "povray_not_installed_here:Renderer"})
    with pytest.raises(InputError, match="renderer 'povray' is not available"):
        table.get("povray")
    ours = Registry("renderer", {"gone": "visynth.sim.render.no_such_backend:Renderer"})
    with pytest.raises(ModuleNotFoundError):
        ours.get("gone")


def test_register_from_above_and_twice_is_refused():
    table = Registry("depth source", {"gt": dict})
    table.register("vio", list)
    table.register("vio", list)  # the same target again (a module imported twice) is fine
    assert table.get("vio") is list and "vio" in table and len(table) == 2
    with pytest.raises(ValueError, match="registered twice"):
        table.register("vio", tuple)


def test_an_entry_point_group_joins_the_table_on_first_read(monkeypatch):
    """A package above the table's owner is found through its entry point, in a process that never imported it."""
    import importlib.metadata
    from types import SimpleNamespace

    asked = []

    def entry_points(group):
        asked.append(group)
        return [SimpleNamespace(name="json", value="json.decoder:JSONDecoder")]

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
    table = Registry("codec", {"plain": dict}, plugins="visynth.codecs")
    assert asked == []  # nothing is read before the table is
    assert table.names() == ("plain", "json") and asked == ["visynth.codecs"]
    import json.decoder

    assert table.get("json") is json.decoder.JSONDecoder
    assert "json" in table and len(table) == 2 and asked == ["visynth.codecs"]  # read once
    table.register("json", "json.decoder:JSONDecoder")  # the package registering itself too: the same target
    with pytest.raises(InputError, match=r"^unknown codec 'yaml'; expected one of plain, json$"):
        table.get("yaml")


def test_dataset_kinds_are_a_registry_and_an_unknown_kind_exits_2(tmp_path, capsys):
    assert isinstance(DATASET_KINDS, Registry) and DATASET_KINDS.names() == ("void", "nyuv2", "tartanair", "visynth")
    assert set(DATASET_PROTOCOL) == set(DATASET_KINDS)  # every kind is evaluated under a protocol of its own
    assert [default_split(k, "test") for k in DATASET_KINDS] == ["test", "test", None, None]
    expected = "unknown dataset kind 'kitti'; expected one of void, nyuv2, tartanair, visynth"
    with pytest.raises(InputError, match=f"^data source: {expected}$"):
        SourceConfig("kitti", str(tmp_path))
    with pytest.raises(InputError, match=f"^{expected}$"):
        frame_groups("kitti", tmp_path)
    code = visynth.cli.main(["eval", "--checkpoint", "none", "--dataset", f"kitti:{tmp_path}", "--out", "x"])
    err = capsys.readouterr().err
    assert code == 2 and err.strip() == f"visynth eval: error: --dataset 'kitti:{tmp_path}': {expected}"
