"""Figures and tables for the book, one module per chapter.

The chapters show the lesson's code and call these for everything a reader does not
need to see: each function takes results from the library and returns a matplotlib
figure (axes labelled with units) or a table with readable headers.
"""
