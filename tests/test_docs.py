"""Docs and notebooks use public names only and cite only files that ship."""

import re
from pathlib import Path

import pytest

import jaxflight as jf

ROOT = Path(__file__).parent.parent
SHIPPED = [
    *ROOT.glob("README.md"),
    *ROOT.glob("docs/*.md"),
    *ROOT.glob("notebooks/*.py"),
    *ROOT.glob("benchmarks/*.md"),
    *ROOT.glob("jaxflight/**/*.py"),
    *ROOT.glob("jaxflight/cases/*.toml"),
]
USER_FACING = [p for p in SHIPPED if p.parts[-2] in ("docs", "notebooks") or p.name == "README.md"]


def test_the_file_lists_are_not_empty():
    assert len(SHIPPED) > 40 and len(USER_FACING) >= 8


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_citation_of_unshipped_notes(path):
    assert "NOTES.md" not in path.read_text(), f"{path} cites NOTES.md, which is not shipped"


@pytest.mark.parametrize("path", USER_FACING, ids=lambda p: str(p.relative_to(ROOT)))
def test_user_facing_code_imports_public_names(path):
    text = path.read_text()
    private = re.findall(r"\bjaxflight\._\w+|\bjf\._\w+", text)
    assert not private, f"{path} uses private names {private}"
    imports = re.findall(r"from jaxflight import \(([^)]*)\)", text)
    imports += re.findall(r"from jaxflight import ([\w, ]+)$", text, flags=re.M)
    for names in imports:
        for name in re.sub(r"#.*", "", names).replace(",", " ").split():
            assert hasattr(jf, name), f"{path}: jaxflight has no public {name!r}"


def test_every_public_name_has_an_api_entry():
    # Each public name of `jaxflight` appears as `::: jaxflight.NAME` on an API page, and
    # every entry names a public object (the site is built with `mkdocs build --strict`).
    entries = set()
    for page in (ROOT / "docs" / "api").glob("*.md"):
        entries |= set(re.findall(r"^::: jaxflight\.(\w+)$", page.read_text(), flags=re.M))
    # (`jaxtyping`: the module the test run's jaxtyping import hook adds to each module.)
    public = {n for n in dir(jf) if not n.startswith("_") and n not in ("cases", "jaxtyping")}
    assert public - entries == set(), "add these to a docs/api/*.md page"
    assert entries - public == set(), "these API entries are not public names"
    nav = (ROOT / "mkdocs.yml").read_text()
    for page in (ROOT / "docs" / "api").glob("*.md"):
        assert f"api/{page.name}" in nav, f"{page.name} is missing from the mkdocs nav"
