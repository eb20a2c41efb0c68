"""Sphinx configuration of the sb3-multicritic documentation (built in CI with warnings as errors)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sb3_multicritic.version import __version__  # noqa: E402

project = "sb3-multicritic"
author = "the sb3-multicritic developers"
copyright = "2026, the sb3-multicritic developers"
version = release = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.doctest",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3
exclude_patterns = ["_build", "results/**/runs/**", "results/paper/figures/**"]
root_doc = "index"

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_inherit_docstrings = False  # the docs of Gymnasium and SB3 methods are theirs
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_mock_imports: list[str] = []

html_theme = "sphinx_rtd_theme"
html_title = f"sb3-multicritic {release}"

doctest_global_setup = """
import torch
torch.set_num_threads(1)
"""
