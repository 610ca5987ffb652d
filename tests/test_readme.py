"""The README stays a newcomer's page, and the links of README.md and docs/ lead somewhere (issue 26 item 6).

The README is at most 250 lines and says what the tool does before how to install it; its first code block holds
the two commands, ``./dev demo`` and ``./dev test``, which ``.ci/run`` runs too. Every relative link of README.md and
docs/*.md names a file of the repository and, with ``#anchor``, a heading of that file.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_LINES = 250

_LINK = re.compile(r"\]\(([^)\s]+)\)")
_FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def _first_code_block(text: str) -> tuple[int, str]:
    """The line number (1-based) where the first fenced block starts, and its content."""
    match = _FENCE.search(text)
    assert match is not None, "README.md has no code block"
    return text[: match.start()].count("\n") + 1, match.group(0)


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = _FENCE.sub("", path.read_text())
    return {_slug(line.lstrip("#")) for line in text.splitlines() if line.startswith("#")}


def _broken_links(path: Path) -> list[str]:
    broken = []
    for target in _LINK.findall(_FENCE.sub("", path.read_text())):
        if re.match(r"[a-z]+:", target):
            continue
        file, _, anchor = target.partition("#")
        linked = (path.parent / file).resolve() if file else path
        if not linked.exists():
            broken.append(f"{path.relative_to(ROOT)}: {target}: no such file")
        elif anchor and linked.suffix == ".md" and anchor not in _anchors(linked):
            broken.append(f"{path.relative_to(ROOT)}: {target}: no such heading")
    return broken


def test_the_readme_is_at_most_250_lines():
    lines = README.read_text().splitlines()
    assert len(lines) <= MAX_LINES, f"README.md has {len(lines)} lines; move the depth to docs/"


def test_the_readme_says_what_the_tool_does_before_how_to_install_it():
    text = README.read_text()
    start, block = _first_code_block(text)
    before = text.splitlines()[: start - 1]
    assert before[0].startswith("# "), "the first line is the title"
    prose = " ".join(line for line in before[1:] if line.strip())
    assert "traffic counts" in prose, "the lines before the first command say what the tool does"
    assert start <= 10, f"the two commands start at line {start}: keep them on the first screen"
    commands = [line.split("#")[0].strip() for line in block.splitlines()[1:-1]]
    assert commands == ["./dev demo", "./dev test"], block


def test_ci_runs_the_readme_test_command():
    lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert "exec ./dev test" in lines


def test_the_dev_script_explains_its_commands():
    result = subprocess.run([str(ROOT / "dev"), "--help"], capture_output=True, text=True, check=False, timeout=30)
    assert result.returncode == 0, result.stderr
    for command in ("./dev demo", "./dev test", "./dev lint"):
        assert command in result.stdout
    wrong = subprocess.run([str(ROOT / "dev"), "nonsense"], capture_output=True, text=True, check=False, timeout=30)
    assert wrong.returncode == 2
    assert "./dev demo" in wrong.stderr


def test_every_relative_link_of_the_readme_and_the_docs_leads_somewhere():
    broken = [problem for path in [README, *sorted((ROOT / "docs").glob("*.md"))] for problem in _broken_links(path)]
    assert not broken, "\n".join(broken)
