"""The display calibration and its screen map (rehabarm.model.display): closed forms of the
rotations and the fit, the inverse, and the bad values a setup file may hold."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rehabarm.errors import ConfigError, InputError
from rehabarm.model.bench import Setup
from rehabarm.model.display import DisplayCalibration

W, H = 1920, 1080
UPS = ["-y", "+y", "-x", "+x"]


def mapped(**calibration: object) -> object:
    setup = Setup(display=DisplayCalibration(**calibration))
    return setup.display.screen_map(setup, W, H)


def test_the_default_fits_both_handles_travel_and_draws_away_from_the_subject_up() -> None:
    m = mapped()
    corners = m.to_px_mm([[-700, -300], [700, 280]])  # the travel's x-y extremes
    # the x extent (1400 mm) limits the scale: (1920 - 2 * 40) / 1400
    assert m.scale_px_per_mm == pytest.approx(1840 / 1400)
    np.testing.assert_allclose(corners[:, 0], [40, 1880])
    assert corners[0, 1] < corners[1, 1]  # -y (away from the subject) is up: a smaller row
    np.testing.assert_allclose(corners.mean(axis=0), [W / 2, H / 2])


@pytest.mark.parametrize("up", UPS)
def test_up_is_drawn_up_and_its_right_hand_to_the_right(up: str) -> None:
    m = mapped(up=up, scale_px_per_mm=2.0, centre_mm=(0.0, 0.0))
    sign, axis = (1.0 if up[0] == "+" else -1.0), "xy".index(up[1])
    u = np.zeros(2)
    u[axis] = sign
    # -y up puts +x (the subject's right) to the right; the other choices turn the picture
    r = np.array([-u[1], u[0]])
    centre, top, right = m.to_px_mm([[0.0, 0.0], 10 * u, 10 * r])
    np.testing.assert_allclose(centre, [W / 2, H / 2])
    np.testing.assert_allclose(top - centre, [0.0, -20.0], atol=1e-9)
    np.testing.assert_allclose(right - centre, [20.0, 0.0], atol=1e-9)


def test_a_mirror_flips_left_and_right_only() -> None:
    plain, mirror = mapped(), mapped(mirrored=True)
    p = np.array([[-400.0, 200.0], [230.0, 50.0]])
    a, b = plain.to_px_mm(p), mirror.to_px_mm(p)
    np.testing.assert_allclose(a[:, 0] + b[:, 0], W)  # reflected about the centre column
    np.testing.assert_allclose(a[:, 1], b[:, 1])


@settings(max_examples=60, derandomize=True, deadline=None)
@given(
    up=st.sampled_from(UPS),
    mirrored=st.booleans(),
    points=st.lists(
        st.tuples(st.floats(-1000, 1000), st.floats(-1000, 1000)), min_size=2, max_size=8
    ),
)
def test_the_map_keeps_shapes_and_inverts(up: str, mirrored: bool, points: list) -> None:
    m = mapped(up=up, mirrored=mirrored)
    p = np.asarray(points)
    px = m.to_px_mm(p)
    np.testing.assert_allclose(m.to_mm_px(px), p, atol=1e-6)
    d_mm = np.linalg.norm(p[1:] - p[0], axis=1)
    d_px = np.linalg.norm(px[1:] - px[0], axis=1)
    np.testing.assert_allclose(d_px, d_mm * m.scale_px_per_mm, rtol=1e-9, atol=1e-6)


def test_the_page_gets_the_same_six_numbers() -> None:
    m = mapped(up="+x", mirrored=True)
    doc = m.as_json()
    p = np.array([123.0, -45.0])
    np.testing.assert_allclose(np.asarray(doc["a"]) @ p + np.asarray(doc["b"]), m.to_px_mm(p))


def test_a_screen_smaller_than_its_margins_is_refused() -> None:
    setup = Setup()
    with pytest.raises(InputError, match="screen 60 x 1080 px"):
        setup.display.screen_map(setup, 60, 1080)


def test_a_setup_file_names_a_bad_calibration() -> None:
    text = '[display]\nup = "north"\n'
    with pytest.raises(ConfigError, match=r"display\.up"):
        Setup.from_toml_text(text, "bench.toml")
    with pytest.raises(ConfigError, match="scale_px_per_mm"):
        Setup.from_toml_text("[display]\nscale_px_per_mm = -1\n", "bench.toml")
    ok = Setup.from_toml_text('[display]\nup = "+x"\nmirrored = true\n', "bench.toml")
    assert ok.display.up == "+x"
    assert ok.display.mirrored


def test_the_guides_example_prints_what_it_says(capsys: pytest.CaptureFixture[str]) -> None:
    text = (Path(__file__).resolve().parents[2] / "docs/guide/display.md").read_text()
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    exec(compile(code, "docs/guide/display.md", "exec"), {})
    said = [line.split("# ")[1].split(":")[0] for line in code.splitlines() if "print(" in line]
    assert capsys.readouterr().out.splitlines() == said
