"""The documentation stays findable and current: a short README, links that resolve, every CLI flag
documented, every published result stamped with its command, commit, date and machine."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from mjlearn.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs").glob("*.md"))
LINK = re.compile(r"\]\(([^)#\s]+)(#[^)\s]*)?\)")


def test_readme_is_short_and_holds_the_two_setup_commands():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    assert "bash scripts/setup.sh && mjlearn run" in text
    assert "bash scripts/setup.sh && python3 -m pytest" in text


def anchors(page: Path) -> set[str]:
    """GitHub's heading anchors of a Markdown page: lowercased, punctuation dropped, spaces to
    hyphens, a repeated heading numbered -1, -2, ...; headings inside code fences do not count."""
    found: set[str] = set()
    fenced = False
    for line in page.read_text().splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and (heading := re.match(r"#{1,6} (.+)", line)):
            slug = re.sub(r"[^\w\- ]", "", heading.group(1).strip().lower()).replace(" ", "-")
            numbered, k = slug, 0
            while numbered in found:
                k += 1
                numbered = f"{slug}-{k}"
            found.add(numbered)
    return found


@pytest.mark.parametrize("page", [ROOT / "README.md", *PAGES], ids=lambda p: p.name)
def test_links_resolve(page):
    for target, anchor in LINK.findall(page.read_text()):
        if target.startswith(("http://", "https://")):
            continue
        linked = page.parent / target
        assert linked.exists(), f"{page.name} links to missing {target}"
        if anchor and linked.suffix == ".md":
            assert anchor[1:] in anchors(linked), f"{page.name} links to {target}{anchor}: no such heading"
    for anchor in re.findall(r"\]\(#([^)\s]+)\)", page.read_text()):
        assert anchor in anchors(page), f"{page.name} links to #{anchor}: no such heading on the page"


def test_every_flag_of_every_verb_is_documented_in_its_section():
    reference = (ROOT / "docs" / "cli.md").read_text()
    shared = reference.split("\n## ")[0]  # the conventions every verb shares (--debug, --config, ...)
    parser = build_parser()
    verbs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    missing = []
    for verb, sub in verbs.items():
        section = re.search(rf"^## mjlearn {re.escape(verb)}\n.*?(?=^## |\Z)", reference, re.S | re.M)
        if section is None:
            missing.append(f"section for {verb}")
            continue
        for action in sub._actions:
            if action.help == argparse.SUPPRESS or isinstance(action, argparse._HelpAction):
                continue
            missing += [
                f"{verb} {flag}"
                for flag in action.option_strings
                if f"`{flag}`" not in section.group(0) and f"`{flag}`" not in shared
            ]
    assert not missing, missing


def test_every_result_is_stamped():
    sections = re.split(r"\n(?=##+ )", (ROOT / "docs" / "results.md").read_text())
    for section in sections[1:]:
        title = section.splitlines()[0]
        stamp = re.search(
            r"> Command: `.+` · commit `[0-9a-f]{7,40}` · \d{4}-\d\d-\d\d · machine: .+", section
        )
        assert stamp, f"results section {title!r} lacks its command/commit/date/machine stamp"


def test_every_benchmark_key_is_documented():
    from mjlearn.bench.runner import SECTIONS

    reference = (ROOT / "docs" / "benchmarks.md").read_text()
    assert not [key for key in SECTIONS if f"`{key}`" not in reference]
