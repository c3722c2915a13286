# SPDX-License-Identifier: BSD-3-Clause
"""The documents hold together: citations in the code, links, the README's contents.

A citation in the code (comments, docstrings, help strings) names a document by its path
from the repository root and one of its headings, after a comma, in asterisks::

    README, *By hand, in three shells*
    docs/experiments/spine.md, *A spine for the full model*

Line breaks (and a comment's ``#``) may fall inside it.  ``README`` is README.md.  A path
under docs/ alone names a file that must exist, and ``formats.md §N`` the numbered section
N of docs/formats.md.
"""

from pathlib import Path
import re
import subprocess

import pytest

REPO = Path(__file__).resolve().parents[1]
CODE = ["body_tracker", "scripts", "test", "launch"]
README_LINES = 450  # the most README.md may have

CITATION = re.compile(r"(README(?:\.md)?|docs/[\w./-]+?\.md),\s+\*([^*]+)\*")
# the README cited in another form: a comma and no heading in asterisks, a heading in
# parentheses, or the README alone in parentheses
MALFORMED = re.compile(r"(?<![/\w])README(?:\.md)?(?:,\s+(?!\*)|\s+\(\*|\))")
DOC_PATH = re.compile(r"(?<![\w./-])docs/[\w./-]+?\.md\b")
SECTION = re.compile(r"\bformats\.md §(\d+)")
LINK = re.compile(r"!?\[([^\]]*)\]\(([^)\s]+)\)")
WORDS = re.compile(r"\b(issues?|sessions?)\b", re.IGNORECASE)
# what must say them: pytest's own hook and its name for a test run; a test that a report
# does not say them
MAY_SAY = {
    "test/conftest.py": (r"pytest_sessionstart\(session\)", r"once per test session"),
    "test/test_experiments.py": (r"\(\"issue\", \"session\"\)",),
}


def headings(path: Path) -> list[str]:
    """The text of every markdown heading of ``path``, outside code fences, in order."""
    found, fenced = [], False
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and re.match(r"#{1,6} ", line):
            found.append(" ".join(line.lstrip("#").strip().rstrip("#").split()))
    return found


def slug(heading: str) -> str:
    """A heading's anchor as GitHub makes it (lower case, punctuation dropped, '-' for ' ')."""
    return re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for h in headings(path):
        s = slug(h)
        out.add(s if s not in seen else f"{s}-{seen[s]}")
        seen[s] = seen.get(s, 0) + 1
    return out


def code_files() -> list[Path]:
    files = [p for d in CODE for p in (REPO / d).rglob("*.py")] + [REPO / "setup.py"]
    return sorted(p for p in files if ".venv" not in p.parts and "build" not in p.parts)


def flat(text: str) -> str:
    """Python source with its line breaks (and comment marks, string breaks) as spaces."""
    text = re.sub(r"\"\s*\n\s*\"", "", text)  # "...a, " "*B*" across two lines
    return re.sub(r"[ \t]*\n[ \t]*(?:#[ \t]*)?", " ", text)


def document(name: str) -> Path:
    return REPO / ("README.md" if name.startswith("README") else name)


def test_every_cited_heading_exists():
    bad = []
    for p in code_files():
        rel = p.relative_to(REPO)
        text = flat(p.read_text())
        for name, heading in CITATION.findall(text):
            doc = document(name)
            heading = " ".join(heading.split())
            if not doc.is_file():
                bad.append(f"{rel}: {name} does not exist")
            elif heading not in headings(doc):
                bad.append(f"{rel}: {name} has no heading {heading!r}")
        for m in MALFORMED.finditer(text):
            bad.append(f"{rel}: {text[m.start() : m.end() + 30]!r}: cite the heading in asterisks")
        for name in DOC_PATH.findall(text):
            if not (REPO / name).is_file():
                bad.append(f"{rel}: {name} does not exist")
        for number in SECTION.findall(text):
            if not any(h.startswith(f"{number}. ") for h in headings(REPO / "docs/formats.md")):
                bad.append(f"{rel}: docs/formats.md has no section {number}")
    assert not bad, "\n".join(bad)


def _project_files() -> list[Path]:
    r = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        pytest.skip("not a git checkout")
    return [REPO / p for p in r.stdout.splitlines() if (REPO / p).is_file()]


def test_no_file_speaks_of_issues_or_sessions():
    """The project's files describe the project, not how its work was organised."""
    me = Path(__file__).resolve()
    bad = []
    for p in _project_files():
        if p.resolve() == me:
            continue
        try:
            data = p.read_bytes()
            if b"\0" in data:
                continue  # binary
            text = data.decode("utf-8")
        except (OSError, UnicodeDecodeError):
            continue
        rel = str(p.relative_to(REPO))
        for allowed in MAY_SAY.get(rel, ()):
            text = re.sub(allowed, "", text)
        for m in WORDS.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            bad.append(f"{rel}:{line}: {m.group(0)!r}")
    assert not bad, "\n".join(bad)


def test_the_readme_is_short_and_its_contents_lead_to_its_headings():
    readme = REPO / "README.md"
    lines = readme.read_text().splitlines()
    assert len(lines) <= README_LINES, f"README.md has {len(lines)} lines, at most {README_LINES}"
    text = "\n".join(lines)
    assert "\n## Contents\n" in text, "README.md needs a '## Contents' section"
    contents = text.split("\n## Contents\n", 1)[1].split("\n## ", 1)[0]
    linked = {target[1:] for _, target in LINK.findall(contents) if target.startswith("#")}
    assert linked, "the contents link no heading"
    missing = linked - anchors(readme)
    assert not missing, f"contents links without a heading: {sorted(missing)}"
    sections = [
        slug(h)
        for h in headings(readme)[1:]
        if h != "Contents" and re.search(rf"^#{{2,3}} {re.escape(h)}$", text, re.M)
    ]
    unlisted = [s for s in sections if s not in linked]
    assert not unlisted, f"headings the contents do not list: {unlisted}"


def test_every_relative_link_leads_somewhere():
    docs = [REPO / "README.md"] + sorted((REPO / "docs").rglob("*.md"))
    bad = []
    for doc in docs:
        rel = doc.relative_to(REPO)
        for _, target in LINK.findall(doc.read_text()):
            if re.match(r"[a-z]+:", target):
                continue  # http:, https:, mailto:
            path, _, anchor = target.partition("#")
            dest = (doc.parent / path).resolve() if path else doc
            if not dest.exists():
                bad.append(f"{rel}: {target}: no such file")
            elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
                bad.append(f"{rel}: {target}: no such heading")
    assert not bad, "\n".join(bad)
