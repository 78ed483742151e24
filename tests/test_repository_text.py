"""The repository speaks for itself: no tracked text file points to a tracker's tickets or their
numbers, to a sitting of work, or to an earlier run by its place in time, words no reader of the
repository can resolve. A comment says why (the paper's section, the measurement, the reason), not
who asked or when.

pytest's own scope of that name (``scope="session"``, ``start_new_session``) is no such reference.
The patterns and examples are assembled from pieces, so that this file does not match itself.
"""

from __future__ import annotations

import re
import subprocess

import pytest

from conftest import REPO_ROOT

ISSUE = "iss" + "ue"
SESSION = "sess" + "ion"
RUN = "r" + "un"

FORBIDDEN = {
    "number": rf"\b{ISSUE}s?\s*#?\s*\d+",
    "brackets": rf"\(\s*{ISSUE}\b",
    "bar": rf"\b{ISSUE}(?:'s)?\s+bars?\b",
    "article": rf"\b(?:the|this|that|an|our|its|which)\s+{ISSUE}(?:'s|s)?\b",
    "tracker": rf"\b{ISSUE}\s+tracker\b|/{ISSUE}s/\d+",
    "sitting": rf"\b(?:this|that|the\s+next|the\s+last|the\s+previous|an\s+earlier|a\s+later|another|"
               rf"each|every|one|a)\s+(?:work\s+)?{SESSION}(?:'s|s)?\b(?!\s*[-=]?\s*scope)",
    # a run named by its place in time is a reference; "stops it before any work" is not
    "run": rf"\bthe\s+{RUN}s?\s+before\b(?!\s+(?:any|all|the|a|an|each|every|its|their|one|it\s+\w*s)\b)"
           rf"|\bthe\s+(?:last|previous|earlier|next)\s+{RUN}s?\b",
}
PATTERN = re.compile("|".join(f"(?P<{name}>{p})" for name, p in FORBIDDEN.items()), re.IGNORECASE)


def tracked_text_files() -> list[str]:
    """Every file ``git ls-files`` lists that is UTF-8 text (no NUL byte)."""
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=REPO_ROOT, check=True, capture_output=True).stdout
    paths = []
    for name in filter(None, listed.decode().split("\0")):
        path = REPO_ROOT / name
        if not path.is_file():
            continue
        data = path.read_bytes()
        if b"\0" in data:
            continue
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:
            continue
        paths.append(name)
    return paths


def offences(text: str) -> list[str]:
    """``line: kind: words`` for each match in ``text``."""
    return [f"{number}: {match.lastgroup}: {match.group(0)!r}"
            for number, line in enumerate(text.splitlines(), 1) for match in PATTERN.finditer(line)]


@pytest.mark.parametrize("text, kind", [
    (f"the bar of {ISSUE} 3", "number"), (f"({ISSUE}: reliability)", "brackets"),
    (f"{ISSUE.title()} bar: at least 200", "bar"), (f"against the {ISSUE}'s bars", "article"),
    (f"in this {SESSION}'s {RUN}", "sitting"), (f"by the next {SESSION}", "sitting"),
    (f"in an earlier {SESSION}", "sitting"), (f"its 49 stages of the {RUN} before", "run"),
    (f"as in the last {RUN}", "run"), (f"the earlier {RUN}s' machine", "run"),
])
def test_the_patterns_catch_each_kind(text, kind):
    assert [hit.split(": ")[1] for hit in offences(text)] == [kind]


@pytest.mark.parametrize("text", [
    f'@pytest.fixture(scope="{SESSION}")', f"Popen(cmd, start_new_{SESSION}=True)",
    f"one tiny pipeline per pytest {SESSION}", f"a {SESSION}-scoped fixture", "Insight #1 of the paper",
    f"the {RUN}'s lock", f"each {RUN} before the report", f"dvc repro {RUN}s the stages before it",
    f"a bad value stops the {RUN} before any work", f"the {RUN} before it starts",
])
def test_the_patterns_spare_ordinary_words(text):
    assert offences(text) == []


def test_this_file_does_not_match_itself():
    assert offences((REPO_ROOT / "tests" / "test_repository_text.py").read_text()) == []


def test_no_tracked_text_file_refers_to_a_tracker_a_sitting_or_an_earlier_run():
    found = {name: hits for name in tracked_text_files()
             if (hits := offences((REPO_ROOT / name).read_text(encoding="utf-8")))}
    assert not found, "\n".join(f"{name}:{hit}" for name, hits in found.items() for hit in hits)
