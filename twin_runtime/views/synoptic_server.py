"""The synoptic page's server: static assets over HTTP and the data over a WebSocket, one port.

``SynopticServer(data, host, port)`` serves, with the ``websockets`` library (asyncio, in a thread of
its own): ``GET /`` the page and ``GET /assets/<file>`` its files (twin_runtime/views/assets: HTML,
JS, CSS and the vendored uPlot), and ``/ws`` the WebSocket that sends a client the data's
``config`` and ``snapshot`` on connect and then, every 1/30 s, what ``take()`` returns
(twin_runtime.views.synoptic_data), as JSON text frames. The server is read-only: whatever a client
sends is read and dropped (the replay controls live in the page). ``start()`` binds (a port in use is
a ViewError), ``stop()`` closes; ``url`` is the page's address.
"""
from __future__ import annotations

import asyncio
import json
import mimetypes
import threading
from pathlib import Path
from typing import Optional

from .errors import LOCALHOST, ViewError, check_port_free

__all__ = ["SynopticServer", "DEFAULT_PORT", "ASSETS"]

DEFAULT_PORT = 8080
ASSETS = Path(__file__).resolve().parent / "assets"
_PUSH_PERIOD_S = 1.0 / 30.0


def _json(obj) -> str:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


class SynopticServer:
    """HTTP + WebSocket server of the synoptic page for one data source."""

    def __init__(self, data, *, host: str = LOCALHOST, port: int = DEFAULT_PORT):
        self.data = data
        self.host = host
        self.port = port
        self._loop: Optional[asyncio.AbstractEventLoop] = None
        self._thread: Optional[threading.Thread] = None
        self._server = None
        self._stop_event = None
        self._clients = set()
        self._ready = threading.Event()
        self._error: Optional[BaseException] = None
        self.frames_sent = 0

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    # -- HTTP
    def _static(self, connection, request):
        from websockets.datastructures import Headers
        from websockets.http11 import Response
        path = request.path.split("?", 1)[0]
        if path == "/ws":
            return None                      # the WebSocket handshake goes on
        if path in ("/", "/index.html"):
            path = "/assets/synoptic.html"
        name = path[len("/assets/"):] if path.startswith("/assets/") else None
        file = (ASSETS / name) if name and "/" not in name and not name.startswith(".") else None
        if file is None or not file.is_file():
            return connection.respond(404, "not found\n")
        body = file.read_bytes()
        ctype = mimetypes.guess_type(file.name)[0] or "application/octet-stream"
        if ctype.startswith("text/") or ctype.endswith("javascript"):
            ctype += "; charset=utf-8"
        return Response(200, "OK", Headers([("Content-Type", ctype),
                                            ("Content-Length", str(len(body))),
                                            ("Cache-Control", "no-store")]), body)

    # -- WebSocket
    async def _handler(self, ws):
        try:
            await ws.send(_json(self.data.config()))
            await ws.send(_json(self.data.snapshot()))
            self._clients.add(ws)
            async for _ignored in ws:        # read-only: a client's messages are dropped
                pass
        except Exception:  # noqa: BLE001 - a client that goes away
            pass
        finally:
            self._clients.discard(ws)

    async def _pusher(self):
        while True:
            await asyncio.sleep(_PUSH_PERIOD_S)
            if not self._clients:
                continue
            msg = self.data.take()
            if msg is None:
                continue
            text = _json(msg)
            for ws in list(self._clients):
                try:
                    await ws.send(text)
                except Exception:  # noqa: BLE001
                    self._clients.discard(ws)
            self.frames_sent += 1

    async def _main(self):
        from websockets.asyncio.server import serve
        self._stop_event = asyncio.Event()
        try:
            server = await serve(self._handler, self.host, self.port,
                                 process_request=self._static, max_size=2 ** 16,
                                 compression=None)
        except OSError as exc:
            self._error = ViewError(f"--port {self.port}: the synoptic page cannot start on "
                                    f"{self.host}:{self.port}: {exc.strerror or exc}")
            self._ready.set()
            return
        self._server = server
        self.port = server.sockets[0].getsockname()[1]
        self._ready.set()
        pusher = asyncio.ensure_future(self._pusher())
        await self._stop_event.wait()
        pusher.cancel()
        server.close()
        await server.wait_closed()

    def _run(self):
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(self._main())
        finally:
            self._loop.close()

    def start(self) -> "SynopticServer":
        try:
            import websockets  # noqa: F401
        except ImportError as exc:
            raise ViewError(f"the synoptic view needs websockets ({exc}): pip install "
                            "websockets") from None
        check_port_free(self.host, self.port, "synoptic page")
        self._thread = threading.Thread(target=self._run, name="synoptic-server", daemon=True)
        self._thread.start()
        self._ready.wait(10.0)
        if self._error is not None:
            raise self._error
        return self

    def stop(self) -> None:
        if self._loop is not None and self._stop_event is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._stop_event.set)
        if self._thread is not None:
            self._thread.join(5.0)
