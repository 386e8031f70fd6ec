# Jupyter Book 1.0.x configuration. Built from the repository root by `make book`:
#   jupyter-book build . --config book/_config.yml --toc book/_toc.yml -W -n --keep-going
title: "Indoor localization of a mobile robot by sensor fusion"
author: "The indoorloc authors, after J. Zhou (2011)"
copyright: "2026"
logo: ""
only_build_toc_files: true
# notebooks/*.ipynb and book/*.ipynb are the copies the launch buttons open (`make
# notebooks`), not sources.
exclude_patterns: [".*", "**/.*", "_build", "lib", "tests", "data", "README.md", "notebooks/exercises",
                   "notebooks/*.ipynb", "book/*.ipynb"]

execute:
  # Every chapter runs on every build: the book is a test.
  execute_notebooks: force
  timeout: 900
  allow_errors: false
  exclude_patterns: []

parse:
  myst_enable_extensions: [amsmath, colon_fence, deflist, dollarmath, substitution]

bibtex_bibfiles:
  - book/references.bib

# Launch buttons need the public repository's address: set repository.url to where this
# book is published (a fork works too). A launch button opens a page's .ipynb (the theme
# links it when one sits beside the source at build time, so `make book` writes those
# copies first, `make notebooks`). The repository holds only the MyST sources, so the
# button is Binder's: Binder builds from .binder/ (the pinned environment.txt), and its
# postBuild writes the same .ipynb copies. Colab opens a notebook straight from the
# repository and has no such step, so it gets no button.
repository:
  url: https://github.com/indoorloc/indoorloc
  path_to_book: ""
  branch: main

launch_buttons:
  notebook_interface: jupyterlab
  binderhub_url: https://mybinder.org
  thebe: false

html:
  use_issues_button: false
  use_repository_button: false
  home_page_in_navbar: true

latex:
  latex_documents:
    targetname: book.tex

sphinx:
  extra_extensions:
    - sphinx_exercise
  # book/_ext/indoorloc_book.py: each page's scripts listed once (a Sphinx 7 bug doubled
  # sphinx-thebe's and the browser logged an error on every page).
  local_extensions:
    indoorloc_book: _ext
  config:
    # MathJax 3 comes from the npm registry at build time (`make book`) and is served
    # from the site itself, so math renders with no network.
    mathjax_path: tex-chtml.js
    html_static_path: [".cache/npm/node_modules/mathjax/es5", "book/_static"]
    # book/_static/indoorloc.css: glued values in the prose's own weight, not bold.
    html_css_files: ["indoorloc.css"]
    # stderr in a cell (warnings, library chatter) becomes a Sphinx warning, and
    # warnings fail the build (-W).
    nb_output_stderr: warn
    nb_execution_raise_on_error: true
    nb_merge_streams: true
    bibtex_reference_style: author_year
    # Exercises and figures numbered per chapter ("Exercise 3.2") so a course can cite them.
    numfig_secnum_depth: 1
    suppress_warnings: ["mystnb.unknown_mime_type"]
