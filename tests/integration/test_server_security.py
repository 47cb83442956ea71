"""The dashboard's security: the bind check, the token, CSRF, Origin and Host."""

from __future__ import annotations

import io
import logging
import os
import subprocess
import sys
from pathlib import Path
from urllib.parse import quote

import pytest
import websockets.exceptions
import websockets.sync.client
from starlette.testclient import WebSocketDenialResponse

from rehabarm.apps.server import create_app, run
from rehabarm.apps.server.logs import RedactToken
from rehabarm.apps.server.security import check_bind
from rehabarm.errors import InputError
from serverkit import BASE, CSRF, WS, Served, client, serve

EXE = str(Path(sys.executable).with_name("rehabarm"))
TOKEN = "k3y-0f-the-op3rator-2024"
SUBJECT = {"pseudonym": "S01", "height_mm": 1765.0}


def _serve(*args: str, cwd: Path, token_env: str | None = None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("REHABARM_TOKEN", "REHABARM_DB")}
    if token_env is not None:
        env["REHABARM_TOKEN"] = token_env
    return subprocess.run(
        [EXE, "serve", "--port", "8765", *args],
        capture_output=True, text=True, timeout=60, cwd=cwd, env=env, check=False,
    )  # fmt: skip


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.20", "::"])
def test_a_non_local_bind_without_a_token_refuses_to_start(tmp_path: Path, host: str) -> None:
    done = _serve("--host", host, cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.startswith(f"rehabarm: error: refusing to listen on {host} without")
    assert "--token" in done.stderr
    assert "REHABARM_TOKEN" in done.stderr
    assert not (tmp_path / "rehabarm.db").exists()  # refused before anything was opened
    short = _serve("--host", host, "--token", "abc", cwd=tmp_path)
    assert short.returncode == 2
    assert "a token of 3 characters" in short.stderr
    from_env = _serve("--host", host, cwd=tmp_path, token_env="abc")  # the env var is read
    assert "a token of 3 characters" in from_env.stderr


def test_the_bind_check_as_a_function() -> None:
    with pytest.raises(InputError, match=r"listen on 0\.0\.0\.0 without an access token"):
        check_bind("0.0.0.0", None)
    with pytest.raises(InputError, match="without an access token"):
        run("0.0.0.0", 8765, "sqlite:///never.db")
    with pytest.raises(InputError, match="token of 5 characters"):
        check_bind("10.0.0.1", "short")
    with pytest.raises(InputError, match="--token is empty"):
        check_bind("127.0.0.1", "  ")
    for host in ("127.0.0.1", "::1", "localhost", "[::1]"):
        check_bind(host, None)
    check_bind("0.0.0.0", TOKEN)
    assert not Path("never.db").exists()


def test_with_a_token_every_request_needs_it(tmp_path: Path) -> None:
    with client(tmp_path, token=TOKEN) as c:
        for url in ("/api/health", "/api/subjects", "/api/sessions", "/static/messages.js"):
            r = c.get(url)
            assert r.status_code == 401, url
        r = c.get("/api/health")
        assert "access token" in r.json()["detail"]
        assert r.headers["www-authenticate"] == "Bearer"
        page = c.get("/")
        assert page.status_code == 401
        assert "/?token=" in page.text
        assert c.get("/api/health", headers={"Authorization": "Bearer wrong"}).status_code == 401
        r = c.post("/api/subjects", json=SUBJECT, headers=CSRF)
        assert r.status_code == 401
        with pytest.raises(WebSocketDenialResponse) as denied:
            c.websocket_connect(WS).__enter__()
        assert denied.value.status_code == 401

        bearer = {"Authorization": f"Bearer {TOKEN}"}
        assert c.get("/api/health", headers=bearer).status_code == 200
        r = c.post("/api/subjects", json=SUBJECT, headers={**bearer, **CSRF})
        assert r.status_code == 201
        with c.websocket_connect(WS, headers=bearer) as ws:
            assert ws.receive_json()["type"] == "hello"

        assert c.get("/?token=wrong", follow_redirects=False).status_code == 401
        assert "rehabarm_token" not in c.cookies
        login = c.get(f"/?token={TOKEN}", follow_redirects=False)
        assert (login.status_code, login.headers["location"]) == (303, "/")
        cookie = login.headers["set-cookie"]
        assert cookie.startswith(f"rehabarm_token={TOKEN};")
        assert "HttpOnly" in cookie
        assert "SameSite=Strict" in cookie
        assert "Path=/" in cookie
        c.cookies.set("rehabarm_token", TOKEN)
        assert c.get("/").status_code == 200
        assert c.get("/api/subjects").json()[0]["pseudonym"] == "S01"
        assert c.get("/static/messages.js").status_code == 200
        with c.websocket_connect(WS) as ws:
            assert ws.receive_json()["type"] == "hello"


def test_state_changes_need_the_csrf_header_and_a_same_origin(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        r = c.post("/api/subjects", json=SUBJECT)
        assert r.status_code == 403
        assert "X-Rehabarm-Request: 1" in r.json()["detail"]
        r = c.post("/api/subjects", json=SUBJECT, headers={"X-Rehabarm-Request": "yes"})
        assert r.status_code == 403
        evil = {**CSRF, "Origin": "http://evil.example"}
        r = c.post("/api/subjects", json=SUBJECT, headers=evil)
        assert r.status_code == 403
        assert "Origin 'http://evil.example'" in r.json()["detail"]
        for method in ("put", "delete"):
            r = getattr(c, method)("/api/subjects/1", headers={"Origin": BASE})
            assert r.status_code == 403, method
        assert c.post("/api/estop").status_code == 403
        assert c.get("/api/subjects").json() == []  # nothing was made
        r = c.post("/api/subjects", json=SUBJECT, headers={**CSRF, "Origin": BASE})
        assert r.status_code == 201
        with pytest.raises(WebSocketDenialResponse) as denied:
            c.websocket_connect(WS, headers={"Origin": "http://evil.example"}).__enter__()
        assert denied.value.status_code == 403
        with c.websocket_connect(WS, headers={"Origin": BASE}) as ws:
            assert ws.receive_json()["type"] == "hello"
        assert "access-control-allow-origin" not in c.options("/api/subjects").headers


def test_without_a_token_only_a_local_host_header_is_served(tmp_path: Path) -> None:
    """DNS rebinding: a foreign name that resolves to 127.0.0.1 is refused."""
    with client(tmp_path) as c:
        r = c.get("/api/health", headers={"Host": "evil.example:8000"})
        assert r.status_code == 403
        assert "Host 'evil.example:8000' is not served" in r.json()["detail"]
        for host in ("127.0.0.1:8000", "localhost:8000", "[::1]:8000", "localhost"):
            assert c.get("/api/health", headers={"Host": host}).status_code == 200, host


@pytest.mark.parametrize(
    ("token", "position"),
    [("tökén-0f-the-op3rator", 2), ("k3y 0f the op3rator", 4), ("k3y-0f-the-op3rator\t", 20)],
)
def test_a_token_a_header_cannot_carry_is_refused_at_start(
    tmp_path: Path, token: str, position: int
) -> None:
    """Headers are latin-1 and a space ends a Bearer token: only 0x21-0x7e can be sent."""
    for host in ("127.0.0.1", "0.0.0.0"):
        with pytest.raises(
            InputError, match=f"outside printable ASCII .the first at position {position}"
        ):
            check_bind(host, token)
    with pytest.raises(InputError, match=r"expected letters, digits and ASCII punctuation"):
        create_app(f"sqlite:///{tmp_path / 'dash.db'}", token=token)
    assert not (tmp_path / "dash.db").exists()  # refused before the database was opened
    done = _serve("--token", token, cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.startswith("rehabarm: error: --token has ")
    assert done.stderr.count("\n") == 1  # one line, no traceback
    assert token.strip() not in done.stderr  # the secret is not echoed
    assert not (tmp_path / "rehabarm.db").exists()


def test_a_token_of_every_printable_ascii_character_works_as_header_and_cookie(
    tmp_path: Path,
) -> None:
    """; , " and \\ end or escape a cookie value: the cookie carries the token percent-encoded."""
    token = "".join(chr(c) for c in range(0x21, 0x7F))
    check_bind("0.0.0.0", token)
    with client(tmp_path, token=token) as c:
        assert c.get("/api/health", headers={"Authorization": f"Bearer {token}"}).status_code == 200
        assert c.get("/api/health").status_code == 401
        login = c.get(f"/?token={quote(token, safe='')}", follow_redirects=False)
        assert login.status_code == 303
        value = login.headers["set-cookie"].split(";", 1)[0].removeprefix("rehabarm_token=")
        assert not set(value) & set(' ;,"\\')  # a cookie-octet string (RFC 6265)
        c.cookies.set("rehabarm_token", value)
        assert c.get("/").status_code == 200
        assert c.get("/api/health").status_code == 200
        c.cookies.clear()
        c.cookies.set("rehabarm_token", quote(token[:-1], safe=""))
        assert c.get("/api/health").status_code == 401


def _get(server: Served, url: str, headers: dict[str, str] | None = None) -> int:
    conn = server.connection()
    conn.request("GET", url, headers=headers or {})
    status = conn.getresponse().status
    conn.close()
    return status


@pytest.mark.slow
def test_the_token_is_in_no_log_line(tmp_path: Path) -> None:
    """uvicorn's access log prints each request line, its query included; its error log each
    WebSocket's: the token (and a wrong guess at it) is redacted in both, the request kept."""
    guess = "k3y-0f-the-op3rator-2025"  # a near miss is a secret too
    with serve(tmp_path, "--token", TOKEN) as server:
        assert _get(server, f"/?token={TOKEN}") == 303
        assert _get(server, f"/?token={guess}") == 401
        assert _get(server, f"/?lang=en&token={quote(TOKEN)}&x=1") == 303
        assert _get(server, f"/api/health?token={TOKEN}") == 401  # only / takes it in the URL
        assert _get(server, f"/api/health?t={TOKEN}") == 401  # the token under any name
        assert _get(server, "/api/health", {"Authorization": f"Bearer {TOKEN}"}) == 200
        with pytest.raises(websockets.exceptions.InvalidStatus) as denied:
            websockets.sync.client.connect(f"ws://127.0.0.1:{server.port}{WS[-8:]}?token={TOKEN}")
        assert denied.value.response.status_code == 401
    output = server.stdout + server.stderr
    assert TOKEN not in output
    assert guess not in output
    assert quote(TOKEN) not in output
    access = server.stdout
    assert access.count('"GET /?token=*** HTTP/1.1" 303') == 1
    assert access.count('"GET /?token=*** HTTP/1.1" 401') == 1
    assert '"GET /?lang=en&token=***&x=1 HTTP/1.1" 303' in access
    assert '"GET /api/health?token=*** HTTP/1.1" 401' in access
    assert '"GET /api/health?t=*** HTTP/1.1" 401' in access
    assert '"GET /api/health HTTP/1.1" 200' in access
    assert '"WebSocket /ws/live?token=***" 401' in server.stderr


def test_the_log_filter_redacts_messages_arguments_and_tracebacks() -> None:
    stream = io.StringIO()
    handler = logging.StreamHandler(stream)
    handler.addFilter(RedactToken(TOKEN))
    log = logging.getLogger("rehabarm.test.redact")
    log.addHandler(handler)
    log.propagate = False
    try:
        log.warning('%s - "%s %s" %d', "127.0.0.1:5", "GET", f"/?token={TOKEN}", 303)
        log.warning(f"the token {TOKEN} in the message itself")
        try:
            raise ValueError(f"/ws/live?token=abc&x={TOKEN}")
        except ValueError:
            log.exception("failed")
    finally:
        log.removeHandler(handler)
    lines = stream.getvalue().splitlines()
    assert lines[0] == '127.0.0.1:5 - "GET /?token=***" 303'
    assert lines[1] == "the token *** in the message itself"
    assert lines[-1] == "ValueError: /ws/live?token=***&x=***"
    assert TOKEN not in stream.getvalue()
