"""The tables of the docs generated from the code (estimator registry, scenario schema), and their tool.

A page holds a generated table between two marker comments::

    <!-- settings-table:start -->
    ...
    <!-- settings-table:end -->

``python docs/_generate.py`` rewrites every marked block of the pages of
the docs folder from the code; ``--check`` only reports the pages that
differ (exit status 1), as ``tests/test_settings_docs.py`` does.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable
from pathlib import Path

from vbitools.estimation.registry import estimators_table, settings_table
from vbitools.pipeline.scenario import scenario_table

__all__ = ["BLOCKS", "render", "marked_pages", "main"]

#: Marker name -> the function that makes its text. ``settings-table NAME``
#: (one estimator's settings) is accepted for every registered NAME.
BLOCKS: dict[str, Callable[[], str]] = {
    "settings-table": settings_table,
    "estimators-table": estimators_table,
    "scenario-table": scenario_table,
}

_NOTE = "<!-- generated from the code by `python docs/_generate.py`: edit the code, not this table -->"
_MARKED = re.compile(r"(?P<start><!-- (?P<name>[\w-]+(?: [\w-]+)?):start -->\n)(?P<body>.*?)"
                     r"(?P<end><!-- (?P=name):end -->)", re.S)


def _block(name: str) -> str:
    kind, _, method = name.partition(" ")
    if kind not in BLOCKS:
        raise RuntimeError(f"unknown generated block {name!r}; blocks are {', '.join(BLOCKS)}")
    text = settings_table(method) if method else BLOCKS[kind]()
    return f"{_NOTE}\n\n{text}\n"


def render(text: str) -> str:
    """``text`` (a page) with every marked block made anew from the code."""
    return _MARKED.sub(lambda match: match["start"] + _block(match["name"]) + match["end"], text)


def marked_pages(docs: Path) -> list[Path]:
    """The Markdown pages under ``docs`` that hold a generated block."""
    return sorted(path for path in Path(docs).rglob("*.md")
                  if "_build" not in path.parts and _MARKED.search(path.read_text(encoding="utf-8")))


def main(argv: list[str] | None = None, *, docs: Path | str = "docs") -> int:
    """Rewrite (or, with ``--check``, compare) the generated blocks of the pages in ``docs``; the exit status."""
    parser = argparse.ArgumentParser(prog="python docs/_generate.py",
                                     description="write the docs' tables generated from the estimator registry")
    parser.add_argument("--check", action="store_true", help="only list the pages that differ from the code")
    args = parser.parse_args(argv)
    stale = []
    for path in marked_pages(Path(docs)):
        text = path.read_text(encoding="utf-8")
        fresh = render(text)
        if fresh != text:
            stale.append(path)
            if not args.check:
                path.write_text(fresh, encoding="utf-8")
    verb = "differs from the code (run python docs/_generate.py)" if args.check else "updated"
    for path in stale:
        print(f"{path}: {verb}")
    return 1 if stale and args.check else 0
