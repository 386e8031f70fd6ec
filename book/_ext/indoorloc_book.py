"""Sphinx fixes the book needs, loaded from book/_config.yml (``sphinx.local_extensions``).

Sphinx 7 lists a script added by ``app.add_js_file(None, body=...)`` after the builder
started twice, once under the name ``None`` and once under ``""`` (fixed in Sphinx 8.2,
sphinx-doc/sphinx#13402; the book's myst-parser needs Sphinx < 8). sphinx-thebe adds its
configuration that way, so every page declared ``const THEBE_JS_URL`` twice and the
browser logged "Identifier 'THEBE_JS_URL' has already been declared".

A glued table is placed with ``{glue:figure}`` (myst-nb has no glue directive for
tables), so Sphinx numbered it as a figure: "Fig. 3.4" under a table. A figure whose
content is a table and no image becomes a :class:`table_figure`, which Sphinx numbers
in the sequence of tables ("Table 3.1") and which ``{numref}`` cites the same way.
"""

from __future__ import annotations

from docutils import nodes
from sphinx.transforms import SphinxTransform
from sphinx.writers.html5 import HTML5Translator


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


class table_figure(nodes.figure):
    """A captioned figure that holds a table: numbered as a table."""


def _holds_table(figure: nodes.figure) -> bool:
    if next(iter(figure.findall(nodes.image)), None) is not None:
        return False
    if next(iter(figure.findall(nodes.table)), None) is not None:
        return True
    return any("<table" in raw.astext() for raw in figure.findall(nodes.raw))


class NumberTablesAsTables(SphinxTransform):
    """Turn each figure that holds a table into a :class:`table_figure`."""

    default_priority = 900  # after the glue directives have placed their outputs

    def apply(self) -> None:
        for fig in list(self.document.findall(nodes.figure)):
            if type(fig) is nodes.figure and _holds_table(fig):
                table = table_figure(fig.rawsource, *fig.children, **fig.attributes)
                fig.replace_self(table)
                for node_id in table["ids"]:  # {numref} finds its target through these
                    self.document.ids[node_id] = table


def setup(app):
    app.add_enumerable_node(
        table_figure,
        "table",
        html=(HTML5Translator.visit_figure, HTML5Translator.depart_figure),
    )
    app.add_transform(NumberTablesAsTables)
    app.connect("html-page-context", _drop_repeated_scripts, priority=900)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
