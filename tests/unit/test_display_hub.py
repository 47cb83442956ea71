"""The display's hub on its own: frames from the latest tick, a sensor's NaN, and failures that
must end neither the frames nor the session (its listener never raises)."""

from __future__ import annotations

import asyncio
import json
import math
from typing import Any

from rehabarm import __version__
from rehabarm.apps.server.display import DisplayHub
from rehabarm.apps.server.live import LiveHub
from rehabarm.model.bench import Setup
from rehabarm.session.events import RoundFinished, RoundStarted

ROW = {"tick_monotonic_s": 1.0, "state": 2, "left_x_m": -0.4, "left_y_m": 0.2,
       "right_x_m": 0.4, "right_y_m": float("nan")}  # fmt: skip


def _frames(latest: Any, seconds: float = 0.2) -> tuple[DisplayHub, list[dict[str, Any]]]:
    hub = DisplayHub(Setup(), LiveHub(__version__, "sim"), latest, rate_hz=100.0)

    async def go() -> list[dict[str, Any]]:
        await hub.start()
        client = hub.attach(None, lambda _: None)
        await asyncio.sleep(seconds)
        await hub.stop()
        return [json.loads(text) for _, text in client.items]

    return hub, asyncio.run(go())


def test_frames_carry_the_latest_tick_and_no_nan() -> None:
    _, got = _frames(lambda: ROW)
    frames = [m for m in got if m["type"] == "frame"]
    assert len(frames) >= 5
    assert [f["seq"] for f in frames] == sorted({f["seq"] for f in frames})
    first = frames[0]
    assert math.isclose(first["left_mm"][0], -400.0)
    assert math.isclose(first["left_mm"][1], 200.0)
    assert first["right_mm"] is None  # a NaN from the sensor: no position, valid JSON
    assert first["state"] == "running"


def test_a_failing_read_is_counted_and_the_frames_go_on() -> None:
    calls = {"n": 0}

    def latest() -> dict[str, Any]:
        calls["n"] += 1
        if calls["n"] <= 3:
            raise RuntimeError("the loop is gone")
        return ROW

    hub, got = _frames(latest)
    assert hub.errors == 3
    assert any(m["type"] == "frame" for m in got)


def test_the_listener_never_raises() -> None:
    live = LiveHub(__version__, "sim")
    hub = DisplayHub(Setup(), live, lambda: None)

    def broken() -> None:
        raise RuntimeError("the plan is gone")

    live.planned_now = broken  # type: ignore[method-assign]
    hub.on_event(RoundStarted(round=0, of=2, phase="reach"))
    hub.on_event(RoundFinished(record=None, done=1, of=2))  # type: ignore[arg-type]
    assert hub.errors == 2


def test_a_mirror_rounds_scene_shows_the_followers_mirrored_goal_and_the_field_zone() -> None:
    from shapely.geometry import Polygon

    from rehabarm import Subject, build_workspaces
    from rehabarm.session.plan import plan_rounds
    from rehabarm.session.protocol import Protocol

    protocol = Protocol.from_mapping({
        "name": "m", "display": {"show_workspace": True, "show_field": True},
        "field": {"d0_mm": 60.0},
        "phases": [{"name": "mirror", "rounds": 2, "task": "mirror_reach", "k": 0.08,
                    "duration_s": 1.0, "targets_mm": [[-380.0, 180.0], [-250.0, 60.0]]}],
    })  # fmt: skip
    spaces = build_workspaces(Subject(height_mm=1765), Setup(), samples=20_000, seed=0)
    plan = plan_rounds(protocol, spaces)
    live = LiveHub(__version__, "sim")
    hub = DisplayHub(Setup(), live, lambda: None)
    sent: list[str] = []
    hub._publish = sent.append  # type: ignore[method-assign]
    live.begin(1, plan, 1, spaces)
    hub.begin(1, protocol, spaces)
    for index in (0, 1):
        live.on_event(RoundStarted(round=index, of=2, phase="mirror"))
        hub.on_event(RoundStarted(round=index, of=2, phase="mirror"))
    first, second = (json.loads(t) for t in sent if json.loads(t)["type"] == "scene")
    assert hub.errors == 0
    assert first["task"] == "mirror_reach"
    assert first["sides"]["left"]["goal_mm"] == [-250.0, 60.0]
    assert first["sides"]["right"]["goal_mm"] == [250.0, 60.0]  # the mirror image, x -> -x
    assert second["sides"]["left"]["goal_mm"] == [-380.0, 180.0]  # reaches alternate
    assert second["sides"]["right"]["start_mm"] == [250.0, 60.0]
    for side in ("left", "right"):
        boundary = Polygon(first["sides"][side]["workspace_mm"])
        zone = Polygon(first["sides"][side]["field_mm"])
        assert boundary.area > zone.area > 0
        # the zone's edge lies d0 inside the boundary
        edge = zone.exterior.interpolate(0.3, normalized=True)
        assert abs(boundary.exterior.distance(edge) - 60.0) < 1.0
