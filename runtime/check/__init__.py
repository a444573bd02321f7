"""Verification: generated code against paths that share nothing with its derivation (``geoswarm verify``)."""

from .rows import check, rel, skipped
from .verify import format_table, verify

__all__ = ["check", "format_table", "rel", "skipped", "verify"]
