"""Verification: generated code against paths that share nothing with its derivation (``geoswarm verify``)."""

from .rows import Row, VerifyResult, check, rel, skipped
from .verify import verify

__all__ = ["Row", "VerifyResult", "check", "rel", "skipped", "verify"]
