"""Figures and tables for the book, one module per chapter.

The chapters show the lesson's code and call these for everything a reader does not
need to see: each function takes results from the library and returns a matplotlib
figure (axes labelled with units) or a table with readable headers.

Two helpers are shared by every chapter: :func:`indoorloc.plots.figures.figure` makes the
figure (not through pyplot, so a glued figure shows once, under its caption) and
:func:`indoorloc.plots.tables.table` formats a table (chosen columns, headers with units,
three significant figures).
"""

import numpy as np

# A number glued into the prose (myst-nb's glue) is formatted from its plain-text repr,
# and NumPy 2 writes a scalar as "np.float64(5.62)", which glue cannot read as a number:
# the book's pages print scalars as NumPy 1.25 did.
np.set_printoptions(legacy="1.25")
