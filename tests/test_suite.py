"""The suite's own bookkeeping: every entry of conftest's slow list names a test file or test that exists, so a
renamed test cannot fall out of the slow set (and into the fast loop) unnoticed."""

import ast
from pathlib import Path

from conftest import SLOW_FILES, SLOW_TESTS

TESTS = Path(__file__).resolve().parent


def test_every_slow_entry_names_an_existing_test():
    for name in SLOW_FILES:
        assert (TESTS / name).is_file(), name
    defined: dict[str, set[str]] = {}  # each file parsed once, however many of its tests are listed
    for entry in SLOW_TESTS:
        file, _, test = entry.partition("::")
        if file not in defined:
            tree = ast.parse((TESTS / file).read_text())
            defined[file] = {node.name for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)}
        assert test in defined[file], entry
