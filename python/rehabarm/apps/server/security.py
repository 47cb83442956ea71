"""The dashboard's guard: the bind check, the access token, CSRF and Host checks.

* Bind: 127.0.0.1, ::1 or localhost by default; any other address only with a token of at
  least :data:`MIN_TOKEN_CHARS` characters (:func:`check_bind`), else the server refuses to
  start.
* Token: with one set, every request needs it, as ``Authorization: Bearer T`` or the
  ``rehabarm_token`` cookie (HttpOnly, SameSite=Strict) that opening ``/?token=T`` sets before
  a redirect to ``/``; without it 401 (JSON for /api and /ws, a short page for the rest).
* CSRF: a state-changing request (POST, PUT, PATCH, DELETE) needs ``X-Rehabarm-Request: 1``
  and, when the browser sends an ``Origin``, the server's own; else 403. A cross-site page
  cannot send the custom header without a CORS preflight, which this server never grants.
  WebSockets from a foreign Origin are refused the same way.
* Host: without a token only a local Host header (localhost, 127.0.0.1, [::1]) is served, so a
  page on another site cannot reach the local server by DNS rebinding.
* Body size: a request body over :data:`MAX_BODY_BYTES` is answered 413 before any route reads
  it (:class:`BodyLimit`), whether it declares its length or comes in chunks.
"""

from __future__ import annotations

import hmac
import json
from collections.abc import Awaitable, Callable, MutableMapping
from http.cookies import CookieError, SimpleCookie
from typing import Any
from urllib.parse import parse_qs, quote, unquote, urlencode

from rehabarm.errors import InputError

__all__ = [
    "COOKIE",
    "CSRF_HEADER",
    "LOCAL_HOSTS",
    "MAX_BODY_BYTES",
    "MIN_TOKEN_CHARS",
    "BodyLimit",
    "Guard",
    "check_bind",
    "check_token",
    "is_local",
]

LOCAL_HOSTS = ("127.0.0.1", "::1", "localhost")
MIN_TOKEN_CHARS = 16  #: the shortest token accepted for a non-local bind
COOKIE = "rehabarm_token"
CSRF_HEADER = "x-rehabarm-request"
UNSAFE_METHODS = ("POST", "PUT", "PATCH", "DELETE")
#: The pages that take ``?token=T`` once (it becomes the cookie, then a redirect without it)
PAGES = ("/", "/display")
#: The largest request body served [bytes]: the largest legitimate one (a subject with its joint
#: ranges, a session start) is a few kB.
MAX_BODY_BYTES = 1024 * 1024
_HOW = (
    "give --token T (or set REHABARM_TOKEN), at least 16 characters, e.g. from "
    "python -c 'import secrets; print(secrets.token_urlsafe())'"
)

Scope = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[MutableMapping[str, Any]]]
Send = Callable[[MutableMapping[str, Any]], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


def is_local(host: str) -> bool:
    """Whether `host` (a bind address or a Host header's name) is this machine only."""
    return host.strip("[]").lower() in LOCAL_HOSTS


def check_token(token: str | None) -> None:
    """Refuse (InputError) a token that is empty or not printable ASCII without spaces (0x21 to
    0x7e): an ``Authorization`` header carries latin-1 only, so such a token could never be
    given as ``Bearer T``."""
    if token is None:
        return
    if not token.strip():
        raise InputError("--token is empty: " + _HOW)
    bad = [i for i, ch in enumerate(token) if not "\x21" <= ch <= "\x7e"]
    if bad:
        raise InputError(
            f"--token has {len(bad)} character(s) outside printable ASCII (the first at "
            f"position {bad[0] + 1}): a space, a control character or a non-ASCII one such as é "
            "cannot be sent in an Authorization header; expected letters, digits and ASCII "
            f"punctuation (0x21-0x7e); {_HOW}"
        )


def check_bind(host: str, token: str | None) -> None:
    """Refuse (InputError) a token that :func:`check_token` refuses, a non-local bind without
    a token, or with one too short to guess."""
    check_token(token)
    if is_local(host):
        return
    if token is None:
        raise InputError(
            f"refusing to listen on {host} without an access token: anyone on the network "
            f"could drive the robot; {_HOW}, or listen on 127.0.0.1 (the default)"
        )
    if len(token) < MIN_TOKEN_CHARS:
        raise InputError(
            f"refusing to listen on {host} with a token of {len(token)} characters: {_HOW}"
        )


def _host_name(host_header: str) -> str:
    """The name of a Host header without its port (``[::1]:8000`` -> ``::1``)."""
    if host_header.startswith("["):
        return host_header[1 : host_header.find("]")]
    return host_header.rsplit(":", 1)[0] if host_header.count(":") == 1 else host_header


class Guard:
    """ASGI middleware applying the module's rules before any route sees a request."""

    def __init__(self, app: ASGIApp, token: str | None) -> None:
        self.app = app
        self.token = token

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        refusal = self._refusal(scope, headers)
        if refusal is None:
            await self.app(scope, receive, send)
            return
        status, body, extra = refusal
        if scope["type"] == "websocket":
            await _deny_websocket(scope, receive, send, status, body)
        else:
            await _respond(send, status, body, extra)

    def _refusal(
        self, scope: Scope, headers: dict[str, str]
    ) -> tuple[int, dict[str, str] | str, list[tuple[str, str]]] | None:
        """(status, JSON detail or HTML page, extra headers) of a refused request, or None."""
        path = scope["path"]
        api = path.startswith(("/api", "/ws"))
        host = headers.get("host", "")
        if self.token is None and not is_local(_host_name(host)):
            return 403, {"detail": f"Host {host!r} is not served: open http://127.0.0.1"}, []
        origin = headers.get("origin")
        scheme = {"ws": "http", "wss": "https"}.get(scope.get("scheme", "http"), scope["scheme"])
        if origin is not None and origin != f"{scheme}://{host}":
            return 403, {"detail": f"Origin {origin!r} is not this server's ({host})"}, []
        if self.token is not None:
            query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
            given = query.get("token", [None])[0]
            if path in PAGES and given is not None and scope["type"] == "http":
                if not hmac.compare_digest(given.encode(), self.token.encode()):
                    return 401, _LOGIN_PAGE.format(why="That token is wrong."), []
                value = quote(self.token, safe="")  # a cookie value holds no ; , " or \
                cookie = f"{COOKIE}={value}; HttpOnly; SameSite=Strict; Path=/"
                rest = urlencode([(k, v) for k, vs in query.items() if k != "token" for v in vs])
                where = f"{path}?{rest}" if rest else path
                return 303, "", [("location", where), ("set-cookie", cookie)]
            if not self._authorised(headers):
                if api:
                    return (
                        401,
                        {
                            "detail": "an access token is needed: Authorization: Bearer T, or "
                            "open /?token=T once in the browser"
                        },
                        [("www-authenticate", "Bearer")],
                    )
                return 401, _LOGIN_PAGE.format(why="This dashboard needs its access token."), []
        unsafe = scope["type"] == "http" and scope["method"] in UNSAFE_METHODS
        if unsafe and headers.get(CSRF_HEADER) != "1":
            return (
                403,
                {
                    "detail": f"a {scope['method']} needs the header X-Rehabarm-Request: 1 "
                    "(protection against cross-site requests)"
                },
                [],
            )
        return None

    def _authorised(self, headers: dict[str, str]) -> bool:
        assert self.token is not None
        want = self.token.encode()
        auth = headers.get("authorization", "")
        if auth[:7].lower() == "bearer " and hmac.compare_digest(auth[7:].strip().encode(), want):
            return True
        cookies = SimpleCookie()
        try:
            cookies.load(headers.get("cookie", ""))
        except CookieError:  # a malformed header carries no token
            return False
        morsel = cookies.get(COOKIE)
        return morsel is not None and hmac.compare_digest(unquote(morsel.value).encode(), want)


class BodyLimit:
    """ASGI middleware answering 413 to a request body over `max_bytes`.

    A ``Content-Length`` over the limit is refused before a byte is read; otherwise the body is
    read here, counting the bytes of every chunk, and handed on whole once it ends within the
    limit. The rest of a refused body is left unread (the server discards it).
    """

    def __init__(self, app: ASGIApp, max_bytes: int = MAX_BODY_BYTES) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = _content_length(scope)
        if declared is not None and declared > self.max_bytes:
            await self._refuse(send, f"Content-Length {declared}")
            return
        chunks: list[bytes] = []
        size = 0
        while True:
            first = await receive()
            if first["type"] != "http.request":  # the client left: the app is told so
                break
            chunk = first.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                await self._refuse(send, f"more than {self.max_bytes} bytes")
                return
            chunks.append(chunk)
            if not first.get("more_body", False):
                first = {"type": "http.request", "body": b"".join(chunks), "more_body": False}
                break
        replayed = False

        async def replay() -> MutableMapping[str, Any]:
            nonlocal replayed
            if not replayed:
                replayed = True
                return first
            return await receive()

        await self.app(scope, replay, send)

    async def _refuse(self, send: Send, what: str) -> None:
        limit = self.max_bytes
        detail = (
            f"request body of {what}: expected at most {limit} bytes ({limit / 2**20:g} MiB); "
            "a subject or a session start is a few kB"
        )
        await _respond(send, 413, {"detail": detail}, [])


def _content_length(scope: Scope) -> int | None:
    """The request's Content-Length, or None when it has none (chunked) or an unreadable one."""
    for key, value in scope["headers"]:
        if key.lower() == b"content-length":
            try:
                return int(value)
            except ValueError:
                return None
    return None


_LOGIN_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>rehabarm: access token needed</title></head>
<body><h1>Access token needed</h1><p>{why}</p>
<p>Open <code>/?token=YOUR_TOKEN</code> once (the token the operator started
<code>rehabarm serve</code> with); the browser then keeps it in a cookie.</p></body></html>
"""


async def _respond(
    send: Send, status: int, body: dict[str, str] | str, extra: list[tuple[str, str]]
) -> None:
    if isinstance(body, dict):
        data, kind = json.dumps(body).encode(), "application/json"
    else:
        data, kind = body.encode(), "text/html; charset=utf-8"
    headers = [(b"content-type", kind.encode()), (b"content-length", str(len(data)).encode())]
    headers += [(k.encode(), v.encode("latin-1")) for k, v in extra]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": data})


async def _deny_websocket(
    scope: Scope, receive: Receive, send: Send, status: int, body: Any
) -> None:
    """Refuse a WebSocket handshake with an HTTP answer where the server can (ASGI's
    websocket.http.response extension), else with close code 1008 (policy violation)."""
    await receive()  # websocket.connect
    if "websocket.http.response" in scope.get("extensions", {}):
        data = json.dumps(body if isinstance(body, dict) else {"detail": "refused"}).encode()
        await send(
            {
                "type": "websocket.http.response.start",
                "status": status,
                "headers": [(b"content-type", b"application/json")],
            }
        )
        await send({"type": "websocket.http.response.body", "body": data})
        return
    await send({"type": "websocket.close", "code": 1008})
