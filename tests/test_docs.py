"""The docs: TOML snippets are valid input (each parses and its sections build); pages and links hold together."""

import re
import tomllib
from pathlib import Path

import pytest

from vbitools.physics.road import RoadProfile, road_from_spec
from vbitools.physics.vehicles import VehicleModel, vehicle_from_preset

DOCS = Path(__file__).resolve().parents[1] / "docs"
SNIPPETS = [(path.name, index, match.group(1))
            for path in sorted(DOCS.glob("*.md"))
            for index, match in enumerate(re.finditer(r"```toml\n(.*?)```", path.read_text(), re.S))]


def test_docs_have_toml_snippets():
    # the road and vehicle pages each show a scenario table (guards the regex above)
    assert {name for name, _, _ in SNIPPETS} >= {"road.md", "vehicles.md"}


@pytest.mark.parametrize("name, index, text", SNIPPETS, ids=[f"{n}-{i}" for n, i, _ in SNIPPETS])
def test_docs_toml_snippet_builds(name, index, text):
    data = tomllib.loads(text)
    assert data, f"{name}: empty TOML snippet {index}"
    if "road" in data:
        assert isinstance(road_from_spec(data["road"]), RoadProfile)
    if "vehicle" in data:
        spec = dict(data["vehicle"])
        assert isinstance(vehicle_from_preset(spec.pop("model"), **spec), VehicleModel)


def _slug(title: str) -> str:
    """The anchor MyST gives a heading (myst_heading_anchors): lower case, punctuation dropped, spaces to '-'."""
    text = re.sub(r"[^\w\- ]", "", title.strip().lower())
    return text.replace(" ", "-")


def _pages():
    return sorted(path for path in DOCS.rglob("*.md") if "_build" not in path.parts)


def test_every_page_is_in_a_toctree():
    # sphinx-build -W fails on a page in no toctree; the index's toctree lists every other page.
    toctree = re.search(r"```\{toctree\}(.*?)```", (DOCS / "index.md").read_text(), re.S).group(1)
    listed = {line.strip() for line in toctree.splitlines() if line.strip() and not line.startswith(":")}
    pages = {str(path.relative_to(DOCS).with_suffix("")) for path in _pages()} - {"index"}
    assert pages - listed == set(), "pages in no toctree"
    assert listed - pages == set(), "toctree entries without a page"


def test_links_between_pages_point_at_existing_sections():
    # sphinx-build -W fails on a link to a missing page or section (myst.xref_missing); sections
    # have anchors only with myst_heading_anchors.
    assert "myst_heading_anchors = 3" in (DOCS / "conf.py").read_text()
    anchors = {path: {_slug(m.group(1)) for m in re.finditer(r"^#+ (.+)$", path.read_text(), re.M)}
               for path in _pages()}
    broken = []
    for path in _pages():
        for target, anchor in re.findall(r"\]\(([\w./-]*\.md)?#([\w-]+)\)", path.read_text()):
            page = (path.parent / target).resolve() if target else path
            if page not in anchors:
                broken.append(f"{path.name}: {target} (no such page)")
            elif anchor not in anchors[page]:
                broken.append(f"{path.name}: {target}#{anchor}")
        for target in re.findall(r"\]\(([\w./-]+\.md)\)", path.read_text()):
            if not (path.parent / target).resolve().is_file():
                broken.append(f"{path.name}: {target} (no such page)")
    assert broken == []


def test_equations_render_without_network_access():
    # The built pages carry their own MathJax (sphinx-mathjax-offline, in the docs extra).
    conf = (DOCS / "conf.py").read_text()
    assert '"sphinx-mathjax-offline"' in conf
    assert "sphinx-mathjax-offline" in (DOCS.parent / "pyproject.toml").read_text()
