"""geoswarm's version: one definition, read by the package, ``geoswarm --version`` and the manifest."""

__version__ = "0.1.0"
