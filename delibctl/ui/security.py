"""Who may see the pages: a token off the loopback interface (Jupyter's way), the host names a
loopback server answers to (a web page elsewhere cannot reach it by rebinding its own name to
127.0.0.1), and headers that let a page load nothing but what this server serves."""

from __future__ import annotations

import ipaddress
import secrets
from collections.abc import Awaitable, Callable, MutableMapping
from http.cookies import SimpleCookie
from typing import Any
from urllib.parse import parse_qsl, urlencode

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
TOKEN_PARAM = "token"

# Everything from this server, nothing inline, no frames: an escaped name can never become
# script, and the page could not call out to another host if it tried.
HEADERS = [
    (b"content-security-policy",
     (b"default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; connect-src 'self'; "
      b"form-action 'self'; base-uri 'none'; frame-ancestors 'none'")),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"cache-control", b"no-store"),
]


def is_loopback(host: str) -> bool:
    """Whether binding to ``host`` serves only this machine (a name other than localhost is not
    looked up: it counts as reachable from elsewhere)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    return secrets.token_urlsafe(24)


async def _plain(send: Send, status: int, text: str, headers: list[tuple[bytes, bytes]] = ()) -> None:  # type: ignore[assignment]
    body = text.encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"text/plain; charset=utf-8"),
                            (b"content-length", str(len(body)).encode()), *HEADERS, *headers]})
    await send({"type": "http.response.body", "body": body})


class Guard:
    """ASGI middleware: the security headers on every response; with a ``token``, a request
    must carry it, as ``?token=`` once (answered by a redirect to the same page without it,
    which sets a cookie) or as that cookie; without, 403. ``hosts``: the Host header values
    accepted (None: any), 400 otherwise."""

    def __init__(self, app: ASGIApp, *, token: str | None, cookie: str, hosts: tuple[str, ...] | None) -> None:
        self.app, self.token, self.cookie, self.hosts = app, token, cookie, hosts

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        if self.hosts is not None and _host_name(headers.get("host", "")) not in self.hosts:
            await _plain(send, 400, "unexpected Host header: open the URL delibctl ui printed")
            return
        if self.token is not None:
            query = parse_qsl(scope.get("query_string", b"").decode("latin-1"), keep_blank_values=True)
            given = [v for k, v in query if k == TOKEN_PARAM]
            if given and secrets.compare_digest(given[0].encode(), self.token.encode()):
                rest = urlencode([(k, v) for k, v in query if k != TOKEN_PARAM])
                where = scope.get("root_path", "") + scope["path"] + (f"?{rest}" if rest else "")
                cookie = f"{self.cookie}={self.token}; Path=/; HttpOnly; SameSite=Strict"
                await _plain(send, 303, "see " + where, [(b"location", where.encode("latin-1")),
                                                         (b"set-cookie", cookie.encode("latin-1"))])
                return
            jar: SimpleCookie = SimpleCookie()
            try:
                jar.load(headers.get("cookie", ""))
            except Exception:  # noqa: BLE001  (a malformed cookie header is no token)
                jar = SimpleCookie()
            held = jar[self.cookie].value if self.cookie in jar else ""
            if not secrets.compare_digest(held.encode(), self.token.encode()):
                await _plain(send, 403, "a token is required: open the URL with ?token=... that delibctl ui printed")
                return

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                message["headers"] = [*message.get("headers", []), *HEADERS]
            await send(message)

        await self.app(scope, receive, with_headers)


def _host_name(host: str) -> str:
    """``Host: 127.0.0.1:8765`` -> ``127.0.0.1``; ``[::1]:8765`` -> ``::1``."""
    if host.startswith("["):
        return host[1:].split("]", 1)[0]
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host
