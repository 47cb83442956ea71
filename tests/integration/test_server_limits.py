"""What a request can make the dashboard do: a 422 echoes at most a short prefix of a value.

The truth is the size of what was sent: an error message never grows with it.
"""

from __future__ import annotations

from pathlib import Path

from rehabarm.server.app import ECHO_CHARS
from serverkit import CSRF, add_subject, client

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
