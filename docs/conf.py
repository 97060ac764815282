"""Sphinx configuration: Markdown pages (MyST) and an API reference from the docstrings."""

project = "bimanual-regrasp"
author = "bimanual-regrasp developers"
copyright = "2026, bimanual-regrasp developers"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build"]
myst_heading_anchors = 3
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True  # Attributes as fields: no duplicates with autodoc's own entries
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": True}
html_theme = "furo"
html_title = "bimanual-regrasp"
