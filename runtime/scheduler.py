"""A scheduler's address as ``--scheduler`` gives it (``tcp://host:port``), parsed before anything else
runs, and reached within a timeout: a closed port, an unknown host or a listener that is no Dask scheduler is
one InputError line, never a traceback or a hang (docs/sweep.md)."""

from __future__ import annotations

import socket
import urllib.parse
from dataclasses import dataclass
from typing import Any

from geoswarm.codegen.errors import InputError
from geoswarm.runtime import extras

SCHEMES = ("tcp", "tls", "ws", "wss")
DEFAULT_PORT = 8786
CONNECT_SECONDS = 10.0


@dataclass(frozen=True)
class Address:
    """A scheduler's address as parsed from ``--scheduler``: scheme, host and port."""

    scheme: str
    host: str
    port: int

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.scheme}://{host}:{self.port}"


def parse_scheduler(text: str) -> Address:
    """``tcp://host:port`` (no scheme: tcp; no port: 8786) as an :class:`Address`; anything else is a
    one-line InputError naming ``scheduler``."""
    hint = "; give SCHEME://HOST:PORT, e.g. tcp://127.0.0.1:8786"
    raw = text.strip()
    url = urllib.parse.urlsplit(raw if "://" in raw else f"tcp://{raw}")
    if url.scheme not in SCHEMES:
        raise InputError(
            f"scheduler {text!r}: unknown scheme {url.scheme!r} (one of {', '.join(SCHEMES)}){hint}", param="scheduler"
        )
    if url.path not in ("", "/") or url.query or url.fragment or url.username or url.password:
        raise InputError(f"scheduler {text!r}: not an address{hint}", param="scheduler")
    try:
        port = url.port
    except ValueError:
        port = -1
    if not url.hostname or port == -1:
        what = "no host" if not url.hostname else "the port must be an integer from 1 to 65535"
        raise InputError(f"scheduler {text!r}: {what}{hint}", param="scheduler")
    if port == 0:
        raise InputError(f"scheduler {text!r}: the port must be an integer from 1 to 65535{hint}", param="scheduler")
    return Address(url.scheme, url.hostname, port or DEFAULT_PORT)


def connect(address: Address, timeout: float = CONNECT_SECONDS) -> Any:
    """A Dask Client of the scheduler at ``address`` within ``timeout`` seconds: a closed port, an unknown
    host or a listener that is no Dask scheduler is one InputError line, never a traceback or a hang."""
    _probe(address, timeout)
    dist: Any = extras.load("distributed")  # untyped: called through Any
    try:
        return dist.Client(str(address), timeout=f"{timeout}s")
    except (OSError, TimeoutError, ValueError) as exc:  # ValueError: a tls address without certificates
        first = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise InputError(
            f"scheduler {address}: no Dask scheduler answered within {timeout:g} s ({first})", param="scheduler"
        ) from None


def _probe(address: Address, timeout: float) -> None:
    """A plain connection first: a closed port or an unknown host is refused at once (Dask would retry until
    the timeout). A Dask scheduler speaks first on tcp (its handshake); a listener that stays silent is
    something else, on which Dask's handshake would wait for ever."""
    try:
        with socket.create_connection((address.host, address.port), timeout=timeout) as sock:
            if address.scheme == "tcp":
                sock.settimeout(timeout)
                if not sock.recv(1):
                    raise InputError(
                        f"scheduler {address}: the listener closed the connection; not a Dask scheduler",
                        param="scheduler",
                    )
    except TimeoutError:
        raise InputError(
            f"scheduler {address}: no Dask scheduler answered within {timeout:g} s", param="scheduler"
        ) from None
    except OSError as exc:
        reason = exc.strerror or str(exc) or type(exc).__name__
        raise InputError(f"scheduler {address}: cannot connect ({reason})", param="scheduler") from None
