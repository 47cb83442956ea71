"""What a request can make the dashboard do: a body over the limit is answered 413 unread, and
a 422 echoes at most a short prefix of a value.

The truth is the size of what was sent: a body of the limit's size is served, one byte more is
refused, whether it declares its length or comes in chunks, and an error message never grows
with it.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from rehabarm.apps.server.app import ECHO_CHARS
from rehabarm.apps.server.security import MAX_BODY_BYTES
from serverkit import CSRF, add_subject, client, serve

HUGE = 50 * 2**20  #: a 50 MB body
JSON = {**CSRF, "content-type": "application/json"}


def _body(size: int, pseudonym: str = "S01") -> bytes:
    """A valid subject, padded with JSON whitespace to `size` bytes."""
    text = json.dumps({"pseudonym": pseudonym, "height_mm": 1765.0}).encode()
    return text + b" " * (size - len(text))


def _chunks(body: bytes, size: int = 64 * 1024) -> Iterator[bytes]:
    """`body` in chunks: sent without a Content-Length (Transfer-Encoding: chunked)."""
    for start in range(0, len(body), size):
        yield body[start : start + size]


def test_a_body_over_the_limit_is_refused_with_or_without_its_length(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        r = c.post("/api/subjects", content=_body(HUGE), headers=JSON)
        assert r.status_code == 413
        assert r.json()["detail"].startswith(f"request body of Content-Length {HUGE}: ")
        assert f"at most {MAX_BODY_BYTES} bytes (1 MiB)" in r.json()["detail"]
        r = c.post("/api/subjects", content=_chunks(_body(HUGE)), headers=JSON)
        assert r.status_code == 413
        assert r.json()["detail"].startswith(f"request body of more than {MAX_BODY_BYTES} bytes")
        for name, size in (("S02", MAX_BODY_BYTES + 1), ("S03", MAX_BODY_BYTES + 1)):
            sent = _body(size, name) if name == "S02" else _chunks(_body(size, name))
            assert c.post("/api/subjects", content=sent, headers=JSON).status_code == 413
        assert c.post("/api/estop", content=_body(HUGE), headers=CSRF).status_code == 413
        assert c.get("/api/subjects").json() == []  # nothing was made
        r = c.post("/api/subjects", content=_body(MAX_BODY_BYTES, "S04"), headers=JSON)
        assert r.status_code == 201, r.text[:200]  # the limit itself is served
        r = c.post("/api/subjects", content=_chunks(_body(MAX_BODY_BYTES, "S05")), headers=JSON)
        assert r.status_code == 201, r.text[:200]
        made = add_subject(c, pseudonym="S06")  # a normal request
        assert [s["pseudonym"] for s in c.get("/api/subjects").json()] == ["S04", "S05", "S06"]
        assert c.get(f"/api/subjects/{made['id']}").json() == made


def test_the_guard_answers_before_a_body_is_read(tmp_path: Path) -> None:
    with client(tmp_path, token="k3y-0f-the-op3rator-2024") as c:
        assert c.post("/api/subjects", content=_body(HUGE), headers=JSON).status_code == 401


@pytest.mark.slow
def test_the_running_server_refuses_a_huge_body_sent_whole_or_in_chunks(tmp_path: Path) -> None:
    """uvicorn itself: the 413 comes once the client has sent its body (the rest unread)."""
    with serve(tmp_path) as server:
        conn = server.connection()
        for body, what in ((_body(HUGE), f"Content-Length {HUGE}"), (_chunks(_body(HUGE)), "more")):
            conn.request("POST", "/api/subjects", body=body, headers=JSON)
            r = conn.getresponse()
            assert r.status == 413
            assert json.loads(r.read())["detail"].startswith(f"request body of {what}")
        conn.request("POST", "/api/subjects", body=_body(2000), headers=JSON)  # the same socket
        r = conn.getresponse()
        assert (r.status, json.loads(r.read())["pseudonym"]) == (201, "S01")
        conn.close()
    assert server.stdout.count('"POST /api/subjects HTTP/1.1" 413') == 2


BIG = 1_000_000  #: characters of a huge value (its body stays under the body limit)


def test_a_422_echoes_a_short_prefix_of_a_huge_value(tmp_path: Path) -> None:
    cases = [
        ({"pseudonym": "x" * BIG, "height_mm": 1765.0}, "pseudonym = 'xxx", f"({BIG} characters)"),
        ({"pseudonym": "S01", "height_mm": "9" * BIG}, "height_mm = '999", f"({BIG} characters)"),
        (
            {
                "pseudonym": "S01",
                "height_mm": 1765.0,
                "rom": {"left": {"elbow_flexion_deg": [1.0] * (BIG // 8)}},
            },
            "rom.left.elbow_flexion_deg = [1.0, 1.0",
            f"({BIG // 8} items)",
        ),
        (
            {"pseudonym": "S01", "height_mm": 1765.0, "rom": {"left": {"j" * BIG: [0.0, 1.0]}}},
            "rom.left.jjj",
            "unknown key",
        ),
    ]
    with client(tmp_path) as c:
        made = add_subject(c)
        for body, start, size in cases:
            for method, url in (("post", "/api/subjects"), ("put", f"/api/subjects/{made['id']}")):
                r = getattr(c, method)(url, json=body, headers=CSRF)
                assert r.status_code == 422, (method, r.text[:200])
                detail = r.json()["detail"]
                assert len(detail) < 400, detail[:400]  # before the rest: never print 1 MB
                assert start in detail, detail
                assert size in detail, detail
        assert c.get("/api/subjects").json() == [made]
        r = c.post("/api/subjects", json={"pseudonym": "S 1", "height_mm": 1765.0}, headers=CSRF)
        assert r.json()["detail"].startswith("pseudonym = 'S 1': ")  # a short value, whole
        value = "-" + "y" * (ECHO_CHARS - 3)  # its repr is ECHO_CHARS long: shown whole too
        r = c.post("/api/subjects", json={"pseudonym": value, "height_mm": 1765.0}, headers=CSRF)
        assert f"pseudonym = {value!r}: " in r.json()["detail"]
        assert "characters)" not in r.json()["detail"]
