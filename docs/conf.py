"""Sphinx configuration: the Markdown pages of docs/ plus the API reference.

Build with ``pip install -e ".[docs]" && sphinx-build -b html docs docs/_build/html``.
"""

import vbitools

project = "vbitools"
author = "vbitools developers"
release = vbitools.__version__
# "sphinx-mathjax-offline" copies MathJax 3 into the built pages, so equations render without
# network access (Sphinx's default loads MathJax from a CDN).
extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.mathjax", "sphinx-mathjax-offline", "numpydoc"]
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3     # links to sections of other pages: [text](page.md#section-title)
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}  # .rst: numpydoc loads autosummary
root_doc = "index"
exclude_patterns = ["_build"]
numpydoc_show_class_members = False
autodoc_mock_imports = []
html_theme = "alabaster"
suppress_warnings = ["myst.header", "ref.citation"]  # numpydoc References are listed, not cited
numpydoc_class_members_toctree = False
