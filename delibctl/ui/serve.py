"""Serving the application with uvicorn on a socket bound here (port 0: a free one, known
before the URL is printed), until SIGINT or SIGTERM."""

from __future__ import annotations

import contextlib
import signal
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from types import FrameType
from typing import TYPE_CHECKING, Any

from delibctl.ui.security import LOOPBACK_NAMES, is_loopback

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore


@dataclass(frozen=True, slots=True)
class Bound:
    """A listening socket and what to tell the user about it."""

    sock: socket.socket
    host: str
    port: int

    def url(self, token: str | None) -> str:
        shown = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{shown}:{self.port}/" + (f"?token={token}" if token else "")


def bind(host: str, port: int) -> Bound:
    """A TCP socket listening on (host, port); OSError (in use, no such address) for the caller to say."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    infos = socket.getaddrinfo(host, port, family, socket.SOCK_STREAM)
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(infos[0][4])
        sock.listen(128)
    except OSError:
        sock.close()
        raise
    return Bound(sock, host, sock.getsockname()[1])


def _server_class() -> Any:
    import uvicorn

    class Server(uvicorn.Server):
        """uvicorn's server, whose signal handling ends serving and says which signal came
        (uvicorn's own raises the signal again once stopped, which would end the process
        without delibctl's one line)."""

        signum: int | None = None

        @contextlib.contextmanager
        def capture_signals(self) -> Iterator[None]:
            previous = {s: signal.signal(s, self.on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
            try:
                yield
            finally:
                for s, h in previous.items():
                    signal.signal(s, h)

        def on_signal(self, signum: int, _frame: FrameType | None) -> None:
            if self.should_exit and signum == signal.SIGINT:
                self.force_exit = True  # a second Ctrl-C: stop waiting for open connections
            self.signum = self.signum or signum
            self.should_exit = True

    return Server


def serve(store: ExperienceStore, bound: Bound, token: str | None, title: str, refresh_s: float = 2.0) -> int | None:
    """Serve until a signal; returns the signal's number (None if the server stopped by itself)."""
    import uvicorn

    from delibctl.ui.app import build_app

    hosts = None if token is not None or not is_loopback(bound.host) else (*LOOPBACK_NAMES, bound.host)
    app = build_app(store, token=token, cookie=f"delibctl_ui_{bound.port}", hosts=hosts, title=title,
                    poll_ms=round(1000 * refresh_s))
    config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off",
                            timeout_graceful_shutdown=2)
    server = _server_class()(config)
    server.run(sockets=[bound.sock])
    return server.signum  # type: ignore[no-any-return]
