"""Sphinx configuration of the API reference (built from the docstrings).

Build: ``python -m sphinx -W -b html docs/api build/api`` (the test suite does
this with warnings as errors: tests/test_api_docs.py).
"""

project = "dropswell"
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon"]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
napoleon_numpy_docstring = True
napoleon_google_docstring = False
html_theme = "alabaster"
exclude_patterns = ["_build"]
# the narrative documentation is Markdown in docs/ (read on the repository); this is the API only
