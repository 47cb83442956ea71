"""The dashboard's wire schema (STYLE.md rule 12): the committed static/messages.js is
the one messages.py renders, and its checkMessage, run in node, accepts the server's messages
and throws on an unknown type or a missing field."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

from rehabarm.apps.server import messages

REPO = Path(__file__).resolve().parents[2]
COMMITTED = REPO / "python" / "rehabarm" / "apps" / "server" / "static" / "messages.js"


def test_the_committed_messages_js_is_current() -> None:
    assert COMMITTED.read_text(encoding="utf-8") == messages.javascript(), (
        "regenerate: python -m rehabarm.apps.server.messages"
        " > python/rehabarm/apps/server/static/messages.js"
    )


def _side() -> dict:
    return {
        "x_mm": 1.0, "y_mm": 2.0, "speed_mm_s": 0.0, "f_human_n": [0, 0], "f_rep_n": [0, 0],
        "k": 0.08, "eta_per_m2": 400.0, "inside": True, "target_mm": None,
    }  # fmt: skip


def test_check_message_in_node(tmp_path: Path) -> None:
    node = shutil.which("node")
    assert node is not None, "node is needed to run the page's side of the schema"
    frame = messages.Frame(
        seq=1, session_id=1, round=0, of=2, phase="reach", state="running", t_s=0.1,
        tick_unix_s=1.0, sent_unix_s=1.01, sides={"left": _side(), "right": _side()},
    ).model_dump(mode="json")  # fmt: skip
    good = [
        messages.Hello(version="0.1.0", device="sim").model_dump(mode="json"),
        frame,
        messages.SessionMsg(session_id=1, status="finished", reason="").model_dump(mode="json"),
    ]
    no_side_field = json.loads(json.dumps(frame))
    del no_side_field["sides"]["right"]["k"]
    no_right = json.loads(json.dumps(frame))
    del no_right["sides"]["right"]
    bad = [
        {"type": "nope"},
        {"version": "x"},
        {k: v for k, v in frame.items() if k != "tick_unix_s"},
        no_side_field,
        no_right,
    ]
    script = tmp_path / "check.js"
    script.write_text(
        COMMITTED.read_text(encoding="utf-8")
        + f"""
const good = {json.dumps(good)};
const bad = {json.dumps(bad)};
const out = {{good: good.map((m) => checkMessage(m).type), bad: []}};
for (const m of bad) {{
  try {{ checkMessage(m); out.bad.push(null); }} catch (e) {{ out.bad.push(e.message); }}
}}
checkPayload("SubjectIn", {{pseudonym: "S01", height_mm: 1765}});
try {{ checkPayload("Subject", {{id: 1}}); out.payload = null; }}
catch (e) {{ out.payload = e.message; }}
console.log(JSON.stringify(out));
""",
        encoding="utf-8",
    )
    done = subprocess.run([node, str(script)], capture_output=True, text=True, check=True)
    out = json.loads(done.stdout)
    assert out["good"] == ["hello", "frame", "session"]
    assert out["bad"] == [
        'unknown message type "nope"',
        'a message needs a "type": {"version":"x"}',
        'frame: missing field "tick_unix_s"',
        'frame.sides.right: missing field "k"',
        'frame.sides: missing key "right"',
    ]
    assert out["payload"] == 'Subject: missing field "pseudonym"'


def test_every_message_model_is_described() -> None:
    for kind, model in messages.MESSAGES.items():
        assert model.model_fields["type"].default == kind
        assert messages.describe(model)["fields"] == list(model.model_fields)
