"""The paper's figures (``geoswarm figures``), computed on the checked-in generated folders."""

from .paper import ERROR_FIELDS, FiguresIndex, make_figures

__all__ = ["ERROR_FIELDS", "FiguresIndex", "make_figures"]
