"""Every relative link of README.md and docs/*.md points at a file that exists; the
README stays short (at most 250 lines) and names no machine path or package registry
host."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.M | re.S)
INLINE_CODE = re.compile(r"`[^`\n]*`")


def relative_links(text: str) -> list[str]:
    """The link targets outside code (fenced blocks and inline code), without their
    #anchor, that are neither URLs nor pure anchors."""
    text = INLINE_CODE.sub("", FENCE.sub("", text))
    found = []
    for target in LINK.findall(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue
        found.append(target.split("#", 1)[0])
    return found


def test_the_link_finder():
    sample = ("[a](docs/a.md) ![b](b.png \"t\") [c](https://x.org) [d](#e) `[f](g.md)`\n"
              "```\n[h](i.md)\n```\n[j](k.md#l)")
    assert relative_links(sample) == ["docs/a.md", "b.png", "k.md"]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_points_at_a_file(page):
    missing = [target for target in relative_links(page.read_text())
               if not (page.parent / target).exists()]
    assert not missing, f"{page.relative_to(ROOT)} links to missing files: {missing}"


def test_the_readme_is_short():
    lines = (ROOT / "README.md").read_text().count("\n")
    assert lines <= 250, f"README.md has {lines} lines (at most 250: move text to docs/)"


MACHINE = re.compile(r"(?<![\w.])(/work/|/home/|/root/|/tmp/|/Users/|[A-Z]:\\\\)")
REGISTRY = re.compile(r"pypi\.org|pythonhosted\.org|registry\.npmjs|proxy\.golang|"
                      r"crates\.io|index\.docker", re.I)


def test_the_readme_names_no_machine_path_or_registry_host():
    text = (ROOT / "README.md").read_text()
    assert not MACHINE.findall(text)
    assert not REGISTRY.findall(text)
