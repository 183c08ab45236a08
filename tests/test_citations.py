"""The package cites the method paper by its title and sections, never by a file path."""

import re
from pathlib import Path

import pytest

_ROOT = Path(__file__).resolve().parents[1]
#: A path to the paper or to a folder outside the repository (the seed text file, the machine's
#: work folder, the design folder beside the repository). Written in pieces so that this file is
#: not itself such a reference.
_OUTSIDE = "sha" + "red"
_FILE_REFERENCE = re.compile("|".join([r"seed/", "contact-point-" + "estimation-paper", "/wo" + "rk/",
                                       r"\.\./" + _OUTSIDE, _OUTSIDE + "/seed"]))


@pytest.mark.parametrize("folder", ["vbitools", "docs"])
def test_no_file_path_citations(folder):
    offenders = []
    for path in sorted((_ROOT / folder).rglob("*")):
        if path.suffix not in {".py", ".md", ".toml", ".rst"}:
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if _FILE_REFERENCE.search(line):
                offenders.append(f"{path.relative_to(_ROOT)}:{number}: {line.strip()}")
    assert not offenders, "cite the paper by its title, not a file path:\n" + "\n".join(offenders)


def test_the_title_is_cited_in_the_package():
    title = "A generalized contact point response estimation"
    cited = [path.name for path in (_ROOT / "vbitools").rglob("*.py")
             if title in " ".join(path.read_text(encoding="utf-8").split())]
    # the contact-point model, symbolic, the coupled simulation, vehicles, analysis and plotting cite it
    assert {"contact_point.py", "symbolic.py", "coupled.py", "analysis.py", "plotting.py"} <= set(cited)
