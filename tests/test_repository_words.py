"""The repository speaks of the project alone: no tracked file tells how the work on it was
organised, cites a design document outside the repository, or names a path outside it."""

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BINARY = {".png", ".gif", ".jpg", ".jpeg", ".pdf", ".npz", ".npy", ".parquet", ".pyc"}
#: (what is wrong, pattern); the domain's own words (agents that walk the aisles, a
#: session-scoped pytest fixture, rounding) stay allowed.
FORBIDDEN = [
    # (patterns and examples are spelled in pieces so that this file does not match itself)
    ("a period of work", re.compile(r"\bsess" r"ions?\b(?!\"\))", re.IGNORECASE)),
    ("the outside design document", re.compile(r"\bDESIGN(\.md|\s?§| section\b|'s\b)")),
    ("a path outside the repository", re.compile(r"/wo" r"rk/|\.\./shared|\bshared/DESIGN")),
    ("a lead or reviewer", re.compile(r"\bthe le" r"ad\b|\blead's\b|\breviewers?\b", re.IGNORECASE)),
    ("an issue number", re.compile(r"\bissues? #?\d+\b", re.IGNORECASE)),
    ("rounds of work", re.compile(r"\brounds? of (work|review)\b", re.IGNORECASE)),
]


def _tracked() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.split()
        files = [ROOT / f for f in out]
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: walk the tree
        skip = {".git", ".venv", "out", "__pycache__", ".pytest_cache"}
        files = [p for p in ROOT.rglob("*") if p.is_file() and not skip & set(p.parts)]
    me = Path(__file__).resolve()
    return [p for p in files if p.suffix.lower() not in BINARY and p.resolve() != me
            and p.exists()]


def _hits(text: str) -> list[str]:
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.replace('scope="session"', "")  # pytest's fixture scope
        for what, pat in FORBIDDEN:
            m = pat.search(line)
            if m:
                out.append(f"{n}: {what}: {m.group(0)!r}")
    return out


def test_the_patterns_catch_what_they_should_and_no_more():
    bad = ["as found in sess" "ion 7", "see ../shared/DESIGN.md", "DESIGN §4 says",
           "/wo" "rk/main/out", "the le" "ad asked", "closes iss" "ue #19",
           "after two rounds of work"]
    good = ['@pytest.fixture(scope="session")', "a reactive agent holds", "rounded to 8 rows",
            "the designed part of a route", "lead = arc / v", "#: a constant", "the design doc"]
    assert all(_hits(s) for s in bad), [s for s in bad if not _hits(s)]
    assert not any(_hits(s) for s in good), [s for s in good if _hits(s)]


def test_no_tracked_file_speaks_of_the_work_behind_it():
    found = []
    for p in _tracked():
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        found += [f"{p.relative_to(ROOT)}:{h}" for h in _hits(text)]
    assert not found, "\n".join(found[:40])
