"""Sphinx fixes the book needs, loaded from book/_config.yml (``sphinx.local_extensions``).

Sphinx 7 lists a script added by ``app.add_js_file(None, body=...)`` after the builder
started twice, once under the name ``None`` and once under ``""`` (fixed in Sphinx 8.2,
sphinx-doc/sphinx#13402; the book's myst-parser needs Sphinx < 8). sphinx-thebe adds its
configuration that way, so every page declared ``const THEBE_JS_URL`` twice and the
browser logged "Identifier 'THEBE_JS_URL' has already been declared".
"""

from __future__ import annotations


def unique_scripts(scripts: list) -> list:
    """``scripts`` without repeats, a nameless script's ``None`` and ``""`` being the same."""
    seen, unique = set(), []
    for js in scripts:
        key = (js.filename or "", js.priority, tuple(sorted(js.attributes.items())))
        if key not in seen:
            seen.add(key)
            unique.append(js)
    return unique


def _drop_repeated_scripts(app, pagename, templatename, context, doctree) -> None:
    scripts = context.get("script_files")
    if scripts:
        # In place: the builder restores its own list after each page.
        scripts[:] = unique_scripts(scripts)


def setup(app):
    app.connect("html-page-context", _drop_repeated_scripts, priority=900)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
