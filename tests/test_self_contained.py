"""The repository speaks for itself: its code, docs, scenario files and examples cite the thesis
(equations, figures, tables) and the decisions recorded in ``docs/decisions/`` — never a document
outside the repository, a team role or a ticket."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: What may not appear: references to documents outside the repository, to the issue tracker,
#: or to people by role.
FORBIDDEN = {
    "a specification outside the repository": re.compile(r"\bSPEC\b"),
    "a file outside the repository": re.compile(r"\.\./shared|\bshared/[\w.-]+\.md|\bPYDRAKE_NOTES\b|\bRELIABILITY\.md\b"),
    "an issue or ticket number": re.compile(r"\b(?:issue|ticket)s? ?#?\d+", re.IGNORECASE),
    "an issue or ticket": re.compile(r"\b(?:the|this|that|an?) (?:issue|ticket)(?:'s|s)?\b",
                                     re.IGNORECASE),
    "an audit report": re.compile(r"\baudit(?:s|ed|or)?\b", re.IGNORECASE),
    "a team role": re.compile(r"\b(?:CEO|the (?:developer|engineer|reviewer|auditor)s?)\b"),
}


def _tracked_text_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:          # not a git checkout (e.g. an sdist): read the tree
        files = [p for p in ROOT.rglob("*") if p.is_file()]
    else:
        files = [ROOT / f for f in out.stdout.splitlines()]
    keep = {".py", ".md", ".yaml", ".yml", ".toml", ".txt", ".cfg"}
    return [p for p in files if p.suffix in keep and p.exists()
            and p.resolve() != Path(__file__).resolve() and ".venv" not in p.parts]


def test_no_reference_outside_the_repository():
    hits = []
    for path in _tracked_text_files():
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            for what, pattern in FORBIDDEN.items():
                if pattern.search(line):
                    hits.append(f"{path.relative_to(ROOT)}:{n}: {what}: {line.strip()[:100]}")
    assert not hits, "the repository must stand on its own:\n" + "\n".join(hits)


@pytest.mark.parametrize("pattern", list(FORBIDDEN.values()), ids=list(FORBIDDEN))
def test_the_patterns_catch_what_they_name(pattern):
    samples = {"a specification outside the repository": "see SPEC §2",
               "a file outside the repository": "as ../shared/STYLE.md says",
               "an issue or ticket number": "closes issue 12",
               "an issue or ticket": "the issue's reading of the claim",
               "an audit report": "the audit measured",
               "a team role": "asked by the CEO"}
    assert any(pattern.search(s) for s in samples.values())


def test_decisions_cited_by_the_code_exist():
    cited = set()
    for path in _tracked_text_files():
        cited |= set(re.findall(r"docs/decisions/[\w.-]+\.md", path.read_text(errors="replace")))
    missing = sorted(c for c in cited if not (ROOT / c).is_file())
    assert not missing, f"cited decision files that do not exist: {missing}"
