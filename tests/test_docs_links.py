"""Every relative link and image in README.md and docs/**/*.md points at a file that exists, and every
``#anchor`` names a heading of its target page under GitHub's slug rules.

A link is ``[text](target)``, ``![alt](target)`` or a reference definition ``[label]: target``,
outside fenced code blocks and inline code. External links (``http:``, ``https:``, ``mailto:``) are
not checked. A target is resolved against the directory of the page that holds it; it may name a
file or a directory (GitHub shows a directory's listing). An anchor is checked where the target is a
Markdown page (or the link is ``#anchor`` alone, the same page): it must equal the slug of one of
that page's headings, or an ``id``/``name`` given in HTML.

GitHub's slugs (github-slugger): the heading's text as rendered (inline code, emphasis and links
reduced to their text), lowercased, every character dropped that is not a letter, a digit, ``_``,
``-`` or a space, and each space turned into ``-``; a slug already taken on the page gets ``-1``,
then ``-2``, ...
"""

from __future__ import annotations

import os
import re
from functools import cache
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted([ROOT / "README.md", *(ROOT / "docs").rglob("*.md")])

FENCE = re.compile(r"^\s{0,3}(`{3,}|~{3,})")
ATX = re.compile(r"^\s{0,3}(#{1,6})(?:[ \t]+(.*?))?(?:[ \t]+#+)?[ \t]*$")
SETEXT = re.compile(r"^\s{0,3}(=+|-+)\s*$")
CODE_SPAN = re.compile(r"(`+)(.+?)\1")
# "](target)" or "](target "title")": the target may hold one level of balanced parentheses
INLINE = re.compile(
    r"\]\(\s*(<[^>\n]*>|[^()\s]*(?:\([^()\s]*\)[^()\s]*)*)(?:\s+(?:\"[^\"]*\"|'[^']*'|\([^)]*\)))?\s*\)"
)
REFERENCE = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*(<[^>]*>|\S+)")
HTML_ID = re.compile(r"<[a-zA-Z][^>]*\s(?:id|name)\s*=\s*[\"']([^\"']+)[\"']")
EXTERNAL = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")  # http:, https:, mailto:, ...


def prose_lines(text: str):
    """(line number, line) outside fenced code blocks."""
    fence = None
    for number, line in enumerate(text.splitlines(), 1):
        m = FENCE.match(line)
        if fence is None and m:
            fence = m.group(1)[0] * len(m.group(1))
            continue
        if fence is not None:
            if line.strip().startswith(fence) and not line.strip().strip(fence[0]):
                fence = None
            continue
        yield number, line


def rendered(text: str) -> str:
    """A heading's text as GitHub renders it: code spans, links, images, emphasis and tags reduced."""
    text = CODE_SPAN.sub(lambda m: m.group(2).strip(), text)
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", text)  # links and images -> their text
    text = re.sub(r"<[^>]+>", "", text)  # HTML tags
    text = re.sub(r"(\*{1,3})(\S(?:.*?\S)?)\1", r"\2", text)  # *em*, **strong**
    text = re.sub(r"(?<!\w)(_{1,3})(\S(?:.*?\S)?)\1(?!\w)", r"\2", text)  # _em_, __strong__
    return text.strip()


def slug(text: str) -> str:
    """github-slugger's slug of a heading's rendered text (before de-duplication)."""
    return re.sub(r"[^\w\- ]", "", rendered(text).lower()).replace(" ", "-")


@cache
def anchors(page: Path) -> frozenset[str]:
    """Every anchor GitHub gives the page: its headings' slugs, de-duplicated, and HTML ids."""
    text = page.read_text(encoding="utf-8")
    seen: dict[str, int] = {}
    found = set(HTML_ID.findall(text))
    previous = ""
    for _, line in prose_lines(text):
        heading = None
        m = ATX.match(line)
        if m:
            heading = m.group(2) or ""
        elif SETEXT.match(line) and previous.strip() and not previous.lstrip().startswith(("|", "-", "*", ">")):
            heading = previous.strip()
        if heading is not None:
            base = slug(heading)
            name = base
            while name in seen:
                seen[base] += 1
                name = f"{base}-{seen[base]}"
            seen[name] = 0
            found.add(name)
        previous = line
    return frozenset(found)


def links(page: Path):
    """(line number, target) for every link, image and reference definition outside code."""
    for number, line in prose_lines(page.read_text(encoding="utf-8")):
        line = CODE_SPAN.sub("", line)
        for m in INLINE.finditer(line):
            yield number, m.group(1).strip("<>")
        m = REFERENCE.match(line)
        if m:
            yield number, m.group(1).strip("<>")


def rel(path: Path) -> str:
    return os.path.relpath(path, ROOT)


def broken(page: Path) -> list[str]:
    problems = []
    for number, target in links(page):
        if not target or EXTERNAL.match(target):
            continue
        path, _, anchor = target.partition("#")
        where = f"{rel(page)}:{number}: {target}"
        dest = (page.parent / unquote(path)).resolve() if path else page
        if not dest.exists():
            problems.append(f"{where}: no such file")
            continue
        if anchor and dest.is_file() and dest.suffix.lower() == ".md" and unquote(anchor) not in anchors(dest):
            problems.append(f"{where}: no heading with this anchor in {rel(dest)}")
    return problems


@pytest.mark.parametrize("page", PAGES, ids=[rel(p) for p in PAGES])
def test_links_resolve(page):
    problems = broken(page)
    assert not problems, "\n".join(problems)


def test_pages_found():
    assert ROOT / "README.md" in PAGES and ROOT / "docs" / "study.md" in PAGES


@pytest.mark.parametrize(
    "heading, expected",
    [
        ("The full grid on the CPU", "the-full-grid-on-the-cpu"),
        ("V100 / CUDA 12 drivers", "v100--cuda-12-drivers"),
        ("From the study to a design: `warpworm codesign`", "from-the-study-to-a-design-warpworm-codesign"),
        ("Against the paper's findings", "against-the-papers-findings"),
        ("PPO on the pruned worms (`--train-episodes N`)", "ppo-on-the-pruned-worms---train-episodes-n"),
        ("Timing defaults: dt = 2e-4 s, T = 0.35 s", "timing-defaults-dt--2e-4-s-t--035-s"),
        ("lambda_0 and **the cap**", "lambda_0-and-the-cap"),
        ("See [the worm](worm.md)", "see-the-worm"),
    ],
)
def test_slug(heading, expected):
    assert slug(heading) == expected


def test_duplicate_headings_are_numbered(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("# Time\n\n## Time\n\n```\n# Time\n```\n\n### Time\n\nText\n----\n")
    assert anchors(page) == {"time", "time-1", "time-2", "text"}
