"""Sphinx configuration of slipbench's documentation site (``make docs``).

The site must work offline: no extension or theme option here loads anything from the network
(``tests/docs/test_docs_site.py`` checks the built HTML).  There is no math extension: the guide
writes its formulas as code, so no page pulls MathJax from a CDN.
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS.parent))

import slipbench  # noqa: E402

project = "slipbench"
author = "the slipbench authors"
copyright = "the slipbench authors"
version = release = slipbench.__version__
html_title = f"slipbench {version}"

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx_gallery.gen_gallery",
    "sphinx_design",
    "config_reference",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
templates_path = ["_templates"]
exclude_patterns = ["_build", "examples/README.txt", "**/GALLERY_HEADER.rst"]

# -- the API reference ---------------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
# The names of ``slipbench.api.__all__`` that are also ``slipbench.<name>`` get a short page that
# points to the one description under ``slipbench`` (the templates read this list).
autosummary_context = {"toplevel": [n for n in slipbench.__all__ if n != "__version__"]}
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"  # numpydoc's Parameters sections carry the types
numpydoc_show_class_members = False  # the autosummary class template lists the members
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
# A public name without a docstring fails the build (GL08), besides tests/docs/test_api_pages.py.
numpydoc_validation_checks = {"GL08"}
numpydoc_validation_exclude = {r"\.__\w+__$", r"\.model_\w+$", r"\.model_config$"}

# Third-party and standard-library types the docstrings name, which nothing in this offline
# build documents (no intersphinx: it would fetch inventories from the network).
nitpick_ignore_regex = [
    ("py:class", r"(numpy|np)\.\w+(\.\w+)*"),
    ("py:class", r"(pathlib\.)?Path"),
    ("py:class", r"pydantic\.\w+(\.\w+)*"),
    ("py:class", r"matplotlib\.\w+(\.\w+)*"),
]

# -- Markdown -------------------------------------------------------------------------------
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3

# -- the gallery (every example runs; a failing one fails the build) ---------------------
sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
    "download_all_examples": False,
    "matplotlib_animations": False,
    "within_subsection_order": "FileNameSortKey",
    "remove_config_comments": True,
    # the computation-times pages load jQuery and DataTables from CDNs: not offline
    "write_computation_times": False,
}

# -- HTML -----------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_static_path: list[str] = []
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "icon_links": [],
    "use_edit_page_button": False,
}
html_show_sourcelink = False
html_copy_source = False
