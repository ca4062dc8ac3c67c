"""Sphinx configuration of polstd's documentation (built by .ci/run with warnings as errors)."""

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
# The tutorial and the validation tables use a catalog of their own, never the user's.
os.environ.setdefault("MPLBACKEND", "Agg")

import polstd  # noqa: E402

project = "polstd"
author = "the polstd developers"
copyright = "2026, the polstd developers"
release = polstd.__version__
version = release.split("+")[0]

extensions = [
    "myst_nb",
    "numpydoc",
    "sphinx_automodapi.automodapi",
    "sphinx.ext.intersphinx",
    "sphinx.ext.mathjax",
    "paper_validation",
    "exposure_tables",
]
source_suffix = {".md": "myst-nb", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "_generated", "examples", "Thumbs.db", ".DS_Store", "jupyter_execute"]
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3
nb_execution_mode = "force"  # the tutorial runs at every build
nb_execution_timeout = 300
nb_execution_raise_on_error = True
numpydoc_show_class_members = False
automodapi_inheritance_diagram = False
automodsumm_inherited_members = False
html_theme = "alabaster"
html_static_path: list[str] = []
html_title = f"polstd {version}"
intersphinx_mapping = {}  # offline builds: no inventories are fetched
