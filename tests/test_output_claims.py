"""base.io's output claims and atomic folder entries, and visynth.cli's two endings: a refusal (one line, exit 2,
the claimed folders removed) and a bug (the traceback kept, one line saying it is a bug, exit 1)."""

from __future__ import annotations

import pytest

import visynth.cli
import visynth.sim.dataset.verify
from visynth.base.errors import InputError
from visynth.base.io import atomic_entries, claim_output, undo_claims_on_refusal


def test_a_folder_claim_makes_the_folder_and_refuses_a_file_in_the_way(tmp_path):
    out = claim_output(tmp_path / "a" / "b", "--out")
    assert out.is_dir()
    (tmp_path / "f.txt").write_text("x")
    with pytest.raises(InputError, match=r"^--out .*f\.txt: a file is in the way"):
        claim_output(tmp_path / "f.txt", "--out")
    with pytest.raises(InputError, match=r"^--out .*f\.txt/sub: .*f\.txt is a file, not a folder"):
        claim_output(tmp_path / "f.txt" / "sub", "--out")
    with pytest.raises(InputError, match="cannot create"):
        claim_output("/proc/visynth_claim_test/out", "--out")


def test_ownership_is_asked_only_of_a_folder_with_visible_entries(tmp_path):
    def ours(folder):
        return (folder / "manifest.json").is_file()

    (tmp_path / "d").mkdir()
    (tmp_path / "d" / ".build.lock").write_text("")  # a killed run's lock: still an empty folder
    claim_output(tmp_path / "d", "--out", is_ours=ours)
    (tmp_path / "d" / "other.txt").write_text("x")
    with pytest.raises(InputError, match="not empty and not visynth's"):
        claim_output(tmp_path / "d", "--out", is_ours=ours)
    (tmp_path / "d" / "manifest.json").write_text("{}")
    claim_output(tmp_path / "d", "--out", is_ours=ours)


def test_a_file_claim_needs_an_extension_and_makes_the_parent(tmp_path):
    assert claim_output(tmp_path / "new" / "sheet.png", "--sheet", "file", (".png",)).parent.is_dir()
    with pytest.raises(InputError, match=r"^--sheet .*sheet: expected a file name ending in \.png"):
        claim_output(tmp_path / "sheet", "--sheet", "file", (".png",))
    with pytest.raises(InputError, match="expected a file name with an extension"):
        claim_output(tmp_path / "sheet", "--sheet", "file")
    with pytest.raises(InputError, match="ending in .png"):
        claim_output(tmp_path / "sheet.jpg", "--sheet", "file", (".png",))
    with pytest.raises(InputError, match="is a folder; expected a file name"):
        claim_output(tmp_path / "new", "--sheet", "file", (".png",))


def test_a_refusal_removes_only_what_the_claims_made(tmp_path):
    (tmp_path / "kept").mkdir()
    with pytest.raises(InputError), undo_claims_on_refusal():
        claim_output(tmp_path / "kept", "--out")
        claim_output(tmp_path / "made" / "deep", "--out")
        (tmp_path / "made" / "deep" / ".build.lock").write_text("")  # a lock or a temporary file: not output
        (tmp_path / "made" / "deep" / ".x.partial-1").mkdir()
        (tmp_path / "made" / "deep" / ".x.partial-1" / "frame.png").write_text("x")
        claim_output(tmp_path / "resumed", "--out")
        (tmp_path / "resumed" / "000000_left.png").write_text("x")  # output made before the refusal: kept
        raise InputError("refused")
    assert (tmp_path / "kept").is_dir() and not (tmp_path / "made").exists()
    assert (tmp_path / "resumed" / "000000_left.png").is_file()
    with pytest.raises(KeyboardInterrupt), undo_claims_on_refusal():  # an interrupt keeps a resumable folder
        claim_output(tmp_path / "resumable", "--out")
        raise KeyboardInterrupt
    assert (tmp_path / "resumable").is_dir()
    claim_output(tmp_path / "outside")  # no undo block open: nothing is recorded, nothing removed
    assert (tmp_path / "outside").is_dir()


def test_atomic_entries_move_in_whole_or_not_at_all(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "other.txt").write_text("kept")
    (out / "cam0").mkdir()
    (out / "cam0" / "old.png").write_text("old")
    with atomic_entries(out) as tmp:
        (tmp / "cam0").mkdir()
        (tmp / "cam0" / "new.png").write_text("new")
        (tmp / "data.csv").write_text("1")
    assert sorted(p.name for p in out.iterdir()) == ["cam0", "data.csv", "other.txt"]
    assert [p.name for p in (out / "cam0").iterdir()] == ["new.png"]  # the entry replaced whole
    with pytest.raises(InputError), atomic_entries(out) as tmp:
        (tmp / "data.csv").write_text("2")
        (tmp / "more.csv").write_text("3")
        raise InputError("a truncated frame")
    assert (out / "data.csv").read_text() == "1" and not (out / "more.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary folder left beside it


def test_the_command_ends_a_bug_with_its_traceback_and_one_line(monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(visynth.sim.dataset.verify, "verify_dataset", broken)
    assert visynth.cli.main(["dataset", "verify", "somewhere"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == "Traceback (most recent call last):" and "ZeroDivisionError: division by zero" in err
    assert err[-1].startswith("visynth dataset: internal error (ZeroDivisionError): this is a bug in visynth")


def test_a_refusal_is_one_line_even_when_the_message_quotes_several(monkeypatch, capsys):
    def refuses(*args, **kwargs):
        raise InputError("somewhere: first line\n  second line")

    monkeypatch.setattr(visynth.sim.dataset.verify, "verify_dataset", refuses)
    assert visynth.cli.main(["dataset", "verify", "somewhere"]) == 2
    assert capsys.readouterr().err == "visynth dataset: error: somewhere: first line second line\n"
