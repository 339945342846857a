"""Files written atomically, and the strict YAML reader every config file goes through.

Every visynth writer puts its bytes under ONE temporary-name scheme, ``.<stem>.partial-<pid><suffix>`` in the
same folder (a rename is atomic only within one file system; the extension is kept because OpenCV and numpy
key on it; the process id keeps two jobs that make the same file, e.g. two trainings filling one cache, off
each other's bytes), then renames into place. So a killed job leaves nothing under a final name; a process's
first write into a folder removes what dead processes left there, and ``remove_temp_files`` finds every
leftover of every writer.
"""

from __future__ import annotations

import os
import re
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import yaml

from visynth.base.errors import InputError

TEMP_MARK = ".partial"
_WRITER_PID = re.compile(re.escape(TEMP_MARK) + r"-(\d+)")


def temp_path(path: str | os.PathLike) -> Path:
    """The temporary name this process writes ``path`` under before the rename."""
    path = Path(path)
    return path.with_name(f".{path.stem}{TEMP_MARK}-{os.getpid()}{path.suffix}")


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path to write ``path``'s content to (a file or a folder); on success rename it
    into place (replacing what was there), on an exception remove it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)
    _remove(tmp)
    _remove_dead_writers_files(path.parent)
    try:
        yield tmp
        if tmp.is_dir() and path.is_dir():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        _remove(tmp)
        raise


_SWEPT: set[Path] = set()  # folders this process has cleared of dead writers' leftovers


def _remove_dead_writers_files(folder: Path) -> None:
    """Remove what killed processes left half-written in ``folder`` (a resumed job's leftovers), once per
    process and folder: the listing is not repeated on every frame a sequence writes. A live process's file
    stays, it is still being written."""
    if folder in _SWEPT:
        return
    _SWEPT.add(folder)
    for p in folder.glob(f".*{TEMP_MARK}-*"):
        pid = _WRITER_PID.search(p.name)
        if pid and not _alive(int(pid.group(1))):
            _remove(p)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


@contextmanager
def atomic_entries(folder: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary folder to write what goes into ``folder``; on success move each of its entries into
    ``folder`` (replacing an entry of the same name), on an exception remove it: a failed writer of many files
    (an export) leaves none of them under its final names, and what else ``folder`` holds is kept."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(folder)
    _remove(tmp)
    _remove_dead_writers_files(folder.parent)
    tmp.mkdir()
    try:
        yield tmp
        folder.mkdir(exist_ok=True)
        for entry in sorted(tmp.iterdir()):
            target = folder / entry.name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(entry, target)
    finally:
        _remove(tmp)


def atomic_write(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` (text is UTF-8 encoded) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data.encode() if isinstance(data, str) else data)


def remove_temp_files(root: str | os.PathLike) -> int:
    """Delete every leftover temporary file or folder below ``root`` (an interrupted writer's). Returns how many."""
    n = 0
    for p in sorted(Path(root).rglob(f".*{TEMP_MARK}*"), key=lambda p: len(p.parts), reverse=True):
        if p.exists():
            _remove(p)
            n += 1
    return n


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        p.unlink(missing_ok=True)


def require_file(path: str | os.PathLike, what: str) -> Path:
    """``path`` is an existing file, else one InputError naming it: "is a folder" or "not found"."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; expected a {what} (a file)")
    if not path.is_file():
        raise InputError(f"{path}: {what} not found")
    return path


def require_folder(path: str | os.PathLike, what: str) -> Path:
    """``path`` is an existing folder, else one InputError naming it: "is a file" or "not found"."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{path}: is a file; expected a {what} (a folder)")
    if not path.is_dir():
        raise InputError(f"{path}: {what} not found")
    return path


def read_yaml_mapping(path: str | os.PathLike, what: str) -> dict:
    """A YAML file that must hold a mapping (every visynth config file), with one clear error otherwise.

    ``what`` names the file's role in the messages, e.g. "dataset config". One rule for every command: a file
    with no settings at all (empty, or only comments) is refused, as a mistake, not read as "all defaults"
    (leave the flag out for that)."""
    path = require_file(path, what)
    try:
        d = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: not valid YAML ({e})") from None
    if d is None:
        raise InputError(f"{path}: the {what} is empty; expected a mapping of settings")
    if not isinstance(d, dict):
        raise InputError(f"{path}: a {what} holds a mapping of settings, got {type(d).__name__}")
    return d


# ------------------------------------------------------------------------------------------- output paths
#
# Every command claims its output paths (``claim_output``) before any work: a file in the way, a parent that
# cannot be made or written, or a file name without its extension ends in one InputError at once, never in
# an OSError after the work. Inside ``undo_claims_on_refusal`` (the `visynth` command runs every command in
# it) the folders a claim made are removed again when the command then refuses its input, so a refused
# command leaves no new empty folder behind. A folder that already holds output (a visible file: frames, a
# checkpoint) is kept, as after an interrupt or a bug: it is a resumable job's, not a refusal's.

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".pdf", ".svg")  # what a figure's file name may end in (matplotlib)
_CLAIMS: list[list[Path]] = []  # a stack: the folders made by claims inside each open undo_claims_on_refusal


@contextmanager
def undo_claims_on_refusal() -> Iterator[None]:
    """Within this block, an ``InputError`` removes every folder ``claim_output`` created that holds no output
    yet (only folders, hidden lock or temporary files), and re-raises."""
    made: list[Path] = []
    _CLAIMS.append(made)
    try:
        yield
    except InputError:
        for p in reversed(made):
            if not _holds_output(p):
                _remove(p)
        raise
    finally:
        _CLAIMS.pop()


def _holds_output(folder: Path) -> bool:
    """True when ``folder`` holds a file outside hidden names (a lock or a temporary file is not output)."""
    return any(
        f.is_file() and not any(part.startswith(".") for part in f.relative_to(folder).parts) for f in folder.rglob("*")
    )


def claim_output(
    path: str | os.PathLike,
    what: str = "--out",
    kind: str = "folder",
    suffixes: tuple[str, ...] | None = None,
    is_ours=None,
) -> Path:
    """Make sure ``path`` can take a command's output, before the command does any work; returns it.

    ``kind="folder"``: the folder is created (with its parents) unless it exists; ``is_ours(path) -> bool``,
    when given, must accept an existing non-empty folder (e.g. "holds a visynth sequence"). ``kind="file"``:
    the name must end in one of ``suffixes`` (any extension when None) and must not be a folder; its parent
    folder is created. ``what`` names the setting in the messages ("--out", "--sheet")."""
    path = Path(path)
    if kind == "file":
        if path.is_dir():
            raise InputError(f"{what} {path}: is a folder; expected a file name" + _ending(suffixes))
        if not path.suffix or (suffixes is not None and path.suffix.lower() not in suffixes):
            raise InputError(f"{what} {path}: expected a file name" + (_ending(suffixes) or " with an extension"))
        _claim_folder(path.parent if str(path.parent) else Path("."), what, path)
        if path.exists() and not os.access(path, os.W_OK):
            raise InputError(f"{what} {path}: the file exists and cannot be written")
        return path
    if kind != "folder":
        raise ValueError(f"claim_output: kind is 'folder' or 'file', got {kind!r}")
    if path.exists() or path.is_symlink():
        if not path.is_dir():
            raise InputError(f"{what} {path}: a file is in the way; expected a folder (or a new name)")
        # (hidden names are a killed run's lock or temporary files: such a folder is still empty)
        if is_ours is not None and any(not p.name.startswith(".") for p in path.iterdir()) and not is_ours(path):
            raise InputError(f"{what} {path}: the folder is not empty and not visynth's; choose an empty or new folder")
    _claim_folder(path, what, path)
    return path


def _ending(suffixes: tuple[str, ...] | None) -> str:
    return f" ending in {' or '.join(suffixes)}" if suffixes else ""


def _claim_folder(folder: Path, what: str, named: Path) -> None:
    """``folder`` exists and is writable afterwards (made, with its parents, when missing), else one InputError
    about ``named`` (the path the user gave)."""
    missing = []
    existing = folder
    while not existing.exists() and not existing.is_symlink():
        missing.append(existing)
        if existing.parent == existing:
            break
        existing = existing.parent
    if existing.exists() and not existing.is_dir():
        raise InputError(f"{what} {named}: {existing} is a file, not a folder")
    if existing.exists() and not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(f"{what} {named}: {existing} is not writable")
    if not missing:
        return
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"{what} {named}: cannot create {folder} ({e.strerror or e})") from None
    if _CLAIMS:
        _CLAIMS[-1].append(missing[-1])  # the top-most folder made: removing it removes the rest
