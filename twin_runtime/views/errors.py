"""The views' one-line errors and the bind rules every view server follows (DESIGN.md: read-only,
127.0.0.1 unless --host)."""
from __future__ import annotations

import errno
import socket
import sys

__all__ = ["ViewError", "LOCALHOST", "warn_host", "check_port_free"]

LOCALHOST = "127.0.0.1"


class ViewError(ValueError):
    """A view that cannot start (port in use, a bag without the twin's topics): one line, exit 2."""


def warn_host(host: str, stream=None) -> None:
    """The one warning line for a server bound elsewhere than the loopback address."""
    if host not in (LOCALHOST, "localhost", "::1"):
        print(f"warning: --host {host}: the view is reachable from other machines (it is "
              "read-only: nothing from a browser reaches the twin)", file=stream or sys.stderr)


def check_port_free(host: str, port: int, what: str = "view") -> None:
    """ViewError (one line) if ``host:port`` cannot be bound (in use, or not an address here)."""
    if port == 0:
        return
    fam = socket.AF_INET6 if ":" in host else socket.AF_INET
    s = socket.socket(fam, socket.SOCK_STREAM)
    try:
        s.bind((host, port))
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise ViewError(f"--port {port}: {host}:{port} is in use (another server on it?); "
                            f"give another --port for the {what}") from None
        raise ViewError(f"--host {host} --port {port}: cannot bind: {exc.strerror}") from None
    finally:
        s.close()
