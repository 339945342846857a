"""base.checks (the shared value checks and the one size syntax, HxW) and base.cli.run_command, through which
`visynth` and the bench scripts end bad input: one message, status 2."""

import subprocess
import sys
from pathlib import Path

import pytest

from visynth.base.checks import parse_size, positive_int, positive_number
from visynth.base.errors import InputError

REPO = Path(__file__).resolve().parent.parent


def test_one_size_syntax_and_the_shared_checks():
    assert parse_size("480x640", "--size") == (480, 640) and parse_size(" 288X384 ", "--size", multiple=32) == (
        288,
        384,
    )
    for bad in ("640", "480x", "0x640", "-1x2", "480*640"):
        with pytest.raises(InputError, match=r"expected HxW \(height x width, e.g. 480x640\)"):
            parse_size(bad, "--size")
    with pytest.raises(InputError, match="both multiples of 32"):
        parse_size("480x650", "--size", multiple=32)
    assert positive_int(3, "n") == 3 and positive_number(0, "x", allow_zero=True) == 0.0
    for value in (0, True, 1.5, "2"):
        with pytest.raises(InputError, match=r"^n: expected an integer >= 1"):
            positive_int(value, "n")
    for value in (0, -1.0, float("nan"), float("inf"), False):
        with pytest.raises(InputError, match=r"^x: expected a number > 0"):
            positive_number(value, "x")


def test_bench_scripts_end_bad_input_in_one_message_and_status_2(tmp_path):
    bench = REPO / "bench" / "dataset.py"
    done = subprocess.run(
        [sys.executable, str(bench), "--size", "160"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr == "bench/dataset.py: error: --size '160': expected HxW (height x width, e.g. 480x640)\n"


def test_every_bench_script_runs_through_the_command_helper():
    """Bad input in any bench script ends as in the commands (base.cli.run_command: one message, status 2)."""
    scripts = sorted((REPO / "bench").glob("*.py")) + [
        REPO / "scripts" / n for n in ("scaffold_only.py", "error_budget.py", "track_life.py")
    ]
    runnable = [p for p in scripts if 'if __name__ == "__main__":' in p.read_text()]
    assert len(runnable) >= 15
    bare = [p.name for p in runnable if "run_command(" not in p.read_text().split('if __name__ == "__main__":')[1]]
    assert bare == []
