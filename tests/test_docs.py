"""The documentation stays true: every `visynth` subcommand and flag it shows exists in the parser, every
"docs/design.md §n" the code cites is a section of docs/design.md, and every relative link resolves (file and
heading anchor)."""

import argparse
import re
import subprocess
from pathlib import Path

from visynth.cli import build_parser
from visynth.training.cli import MONO_HELP
from visynth.training.mono.spec import ESTIMATORS

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def flags(parser: argparse.ArgumentParser) -> set[str]:
    return {s for a in parser._actions for s in a.option_strings}


def command_lines(text: str) -> list[str]:
    """`visynth ...` invocations in code blocks (continuation lines joined) and in inline code."""
    out = []
    for block in re.findall(r"```[a-z]*\n(.*?)```", text, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split("#", 1)[0].strip()
            if line.startswith(("visynth ", ".venv/bin/visynth ", "$V ")):
                out.append(line.split("visynth ", 1)[-1] if "visynth " in line else line[3:])
    out += [m[len("visynth ") :] for m in re.findall(r"`(visynth [^`]+)`", text)]
    return out


def resolve(root: argparse.ArgumentParser, words: list[str]) -> tuple[argparse.ArgumentParser, list[str]]:
    parser, path = root, []
    for w in words:
        sub = subcommands(parser)
        if w not in sub:
            break
        parser, path = sub[w], [*path, w]
    return parser, path


def test_every_documented_subcommand_and_flag_exists():
    root = build_parser()
    seen, problems = 0, []
    for doc in DOCS:
        for line in command_lines(doc.read_text()):
            words = line.replace("[", " ").replace("]", " ").replace("|", " ").split()
            parser, path = resolve(root, words)
            if not path:
                if words and not words[0].isupper():  # COMMAND is a placeholder
                    problems.append(f"{doc.name}: unknown subcommand in `visynth {line}`")
                continue
            rest = words[len(path) :]
            if subcommands(parser) and rest and rest[0] != "...":  # a bare group (`visynth imu`) names the group
                problems.append(f"{doc.name}: `visynth {line}` names no subcommand of {' '.join(path)}")
            known = flags(parser)
            for flag in re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", line):
                if flag not in known and flag != "--":
                    problems.append(f"{doc.name}: `visynth {' '.join(path)}` has no flag {flag}")
            seen += 1
    assert seen > 30  # the check saw the command reference
    assert not problems, "\n".join(problems)


def github_anchor(heading: str) -> str:
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def test_links_and_design_references_resolve():
    problems = []
    for doc in DOCS:
        for target in re.findall(r"\]\(([^)\s]+)\)", doc.read_text()):
            if re.match(r"[a-z]+://", target):
                continue
            file, _, anchor = target.partition("#")
            path = (doc.parent / file).resolve() if file else doc
            if not path.exists():
                problems.append(f"{doc.name}: link to missing {target}")
            elif anchor and path.suffix == ".md":
                anchors = {github_anchor(h) for h in re.findall(r"^#+ (.+)$", path.read_text(), flags=re.M)}
                if anchor not in anchors:
                    problems.append(f"{doc.name}: no heading #{anchor} in {file or doc.name}")
    sections = set(re.findall(r"^## (\d+)\. ", (ROOT / "docs" / "design.md").read_text(), flags=re.M))
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    for name in tracked:
        if not name.endswith((".py", ".md", ".yaml", ".sh", ".toml")) or name == "tests/test_docs.py":
            continue
        if not (ROOT / name).is_file():
            continue
        text = (ROOT / name).read_text()
        if re.search(r"DESIGN\.md", text):
            problems.append(f"{name}: cites DESIGN.md, which is not in the repository (docs/design.md is)")
        for n in re.findall(r"design\.md\)? §(\d+)", text):
            if n not in sections:
                problems.append(f"{name}: cites design.md §{n}, which docs/design.md does not have")
    assert not problems, "\n".join(problems)


def test_the_command_index_lists_every_subcommand():
    index = (ROOT / "docs" / "commands.md").read_text().split("\n## ", 1)[0]
    listed = set(re.findall(r"`([a-z][a-z-]*(?: [a-z]+)?)`", index))
    missing = []
    for name, parser in subcommands(build_parser()).items():
        names = [f"{name} {s}" for s in subcommands(parser)] or [name]
        missing += [n for n in names if n not in listed]
    assert not missing, f"docs/commands.md's index does not list {missing}"


def test_every_flag_of_every_subcommand_is_documented():
    text = "\n".join(doc.read_text() for doc in DOCS)

    def leaves(parser, path):
        sub = subcommands(parser)
        if not sub:
            yield path, parser
        for name, p in sub.items():
            yield from leaves(p, [*path, name])

    missing = [
        f"visynth {' '.join(path)} {flag}"
        for path, parser in leaves(build_parser(), [])
        for flag in sorted(flags(parser))
        if flag.startswith("--") and flag != "--help" and flag not in text
    ]
    assert not missing, "undocumented flags: " + ", ".join(missing)


def test_the_mono_help_names_every_kind_of_the_mono_registry():
    """`--mono`'s help is written out (the parser imports no torch); it must still say every kind there is."""
    named = set(re.findall(r"(?:^|\| )([a-z_]+)[:\[]", MONO_HELP))
    assert named == set(ESTIMATORS), named ^ set(ESTIMATORS)
