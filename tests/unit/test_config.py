"""Subject and Setup: defaults, TOML loading, and every documented bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rehabarm import ConfigError, Setup, Subject
from rehabarm.model.subject import JOINTS


def write(tmp_path: Path, text: str, name: str = "cfg.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_example_files_are_the_defaults(examples: Path) -> None:
    assert Subject.from_toml(examples / "subject.toml") == Subject(height_mm=1765)
    assert Setup.from_toml(examples / "setup.toml") == Setup()


def test_winter_ratios_and_paper_shoulder_offset() -> None:
    s = Subject(height_mm=1800)
    assert s.upper_arm_m == pytest.approx(0.186 * 1.8)
    assert s.forearm_m == pytest.approx(0.146 * 1.8)
    assert s.hand_m == pytest.approx(0.108 * 1.8)
    assert s.grip_m == pytest.approx(0.5 * 0.108 * 1.8)
    assert s.shoulder_offset_m == pytest.approx(0.179 * 1.8)


def test_measured_lengths_override_ratios() -> None:
    s = Subject(
        height_mm=1800,
        upper_arm_mm=300,
        forearm_mm=250,
        hand_mm=180,
        shoulder_offset_mm=200,
        grip_fraction=0.25,
    )
    assert (s.upper_arm_m, s.forearm_m, s.hand_m) == pytest.approx((0.30, 0.25, 0.18))
    assert s.shoulder_offset_m == pytest.approx(0.2)
    assert s.grip_m == pytest.approx(0.045)


def test_joint_ranges_default_to_aaos_and_override_per_side(tmp_path: Path) -> None:
    path = write(tmp_path, "height_mm = 1700\n[rom.right]\nshoulder_flexion_deg = [-40, 120]\n")
    s = Subject.from_toml(path)
    left, right = s.joint_limits_rad("left"), s.joint_limits_rad("right")
    assert left.shape == right.shape == (len(JOINTS), 2)
    assert np.rad2deg(left[0]) == pytest.approx([-60, 180])
    assert np.rad2deg(right[0]) == pytest.approx([-40, 120])
    assert np.allclose(left[1:], right[1:])
    assert np.rad2deg(left[3]) == pytest.approx([0, 150])  # AAOS elbow flexion


@pytest.mark.parametrize(
    ("text", "field", "fragment"),
    [
        ("height_mm = 3000", "height_mm", "expected 1000 <= value <= 2300 (mm)"),
        ("height_mm = 500", "height_mm", "expected 1000 <= value <= 2300"),
        ("height = 1765", "height", "missing unit? did you mean 'height_mm'"),
        ("height_mm = 1765\nweight_kg = 80", "weight_kg", "unknown key; expected one of"),
        ("affected_side = 'left'", "height_mm", "required field is missing"),
        ('height_mm = "1765"', "height_mm", "valid number"),
        ("height_mm = nan", "height_mm", "finite"),
        ("height_mm = 1765\ngrip_fraction = 1.5", "grip_fraction", "0 <= value <= 1"),
        ("height_mm = 1765\naffected_side = 'both'", "affected_side", "'left', 'right'"),
        (
            "height_mm = 1765\n[rom.left]\nelbow_flexion_deg = [140, 10]",
            "rom.left.elbow_flexion_deg",
            "min 140 > max 10",
        ),
        (
            "height_mm = 1765\n[rom.left]\nelbow_flexion_deg = [0, 200]",
            "rom.left.elbow_flexion_deg",
            "expected -30 <= min <= max <= 170 (deg)",
        ),
        (
            "height_mm = 1765\n[rom.left]\nelbow_flexion_deg = [0, 90, 100]",
            "rom.left.elbow_flexion_deg",
            "at most 2 items",
        ),
        ("height_mm = 1765\n[rom.middle]", "rom.middle", "expected one of: left, right"),
    ],
)
def test_bad_subject_files_name_field_value_and_range(
    tmp_path: Path, text: str, field: str, fragment: str
) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        Subject.from_toml(path)
    err = info.value
    assert err.field == field
    assert fragment in err.expected
    assert str(path) in str(err)
    assert isinstance(err, ValueError)


def test_error_gives_the_line_of_the_offending_key(tmp_path: Path) -> None:
    path = write(tmp_path, "height_mm = 1765\n\n[rom.left]\nelbow_flexion_deg = [150, 0]\n")
    with pytest.raises(ConfigError) as info:
        Subject.from_toml(path)
    assert info.value.source == f"{path}:4"
    assert str(info.value).startswith(f"{path}:4: rom.left.elbow_flexion_deg = [150, 0]")


def test_segments_that_cannot_belong_to_the_height_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"arm length .* exceeds 0\.6 x height"):
        Subject.from_mapping({"height_mm": 1200, "upper_arm_mm": 400, "forearm_mm": 350})


def test_malformed_and_missing_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not valid TOML"):
        Subject.from_toml(write(tmp_path, "height_mm = = 3"))
    with pytest.raises(ConfigError, match="file not found"):
        Subject.from_toml(tmp_path / "absent.toml")


@pytest.mark.parametrize(
    ("text", "field", "fragment"),
    [
        ("d4_mm = 50", "d4_mm", "expected 100 <= value <= 1200 (mm)"),
        ("la = 150", "la", "missing unit? did you mean 'la_mm'"),
        ("[travel.left]\nx_mm = [-20, -700]\ny_mm = [0, 1]", "travel.left.x_mm", "min -20 > max"),
        ("[travel.left]\nx_mm = [-700, -20]", "travel.left.y_mm", "required field is missing"),
        ("handle_height_mm = 400", "", "outside the left handle's z travel [-100, 100] mm"),
        ("d4_mm = 140\nhandle_height_mm = 150", "", "expected the shoulders above the handles"),
    ],
)
def test_bad_setup_files(tmp_path: Path, text: str, field: str, fragment: str) -> None:
    with pytest.raises(ConfigError) as info:
        Setup.from_toml(write(tmp_path, text))
    assert info.value.field == field
    assert fragment in info.value.expected


def test_configs_are_immutable() -> None:
    s = Subject(height_mm=1765)
    with pytest.raises(ValueError, match="frozen"):
        s.height_mm = 1800  # type: ignore[misc]


def test_shoulders_follow_eq_1_2() -> None:
    setup, subject = Setup(), Subject(height_mm=1765)
    s = 0.179 * 1.765
    for side, sign in (("left", -1), ("right", 1)):
        p = setup.shoulder_position_m(side, subject)
        assert p == pytest.approx([sign * s, 0.5 * 0.6 + 0.1, 0.150 - 0.645])


def test_axis_frame_shifts_x_by_half_lb() -> None:
    setup = Setup(lb_mm=600)
    p = np.array([[-0.4, 0.2, 0.0], [-0.23, 0.05, 0.01]])
    left = setup.device_to_axis("left", p)
    assert left[:, 0] == pytest.approx(p[:, 0] + 0.3)
    assert left[:, 1:] == pytest.approx(p[:, 1:])
    assert setup.device_to_axis("right", -p)[:, 0] == pytest.approx(-p[:, 0] - 0.3)
    assert setup.axis_to_device("left", left) == pytest.approx(p)


def test_plane_follows_handle_height() -> None:
    assert Setup().plane_z_m == 0.0
    assert Setup(handle_height_mm=200).plane_z_m == pytest.approx(-0.05)  # z points down


def test_constructing_in_code_raises_the_same_error() -> None:
    with pytest.raises(ConfigError) as info:
        Subject(height_mm=3000)
    assert info.value.source == "Subject"
    assert info.value.field == "height_mm"


def test_the_json_schema_states_every_bound_within_checks() -> None:
    """Each bound is checked at load (ConfigError) and said in the JSON schema, so a client of
    the dashboard's OpenAPI schema knows it; a [min, max] pair bounds both items."""
    schema = Subject.model_json_schema()
    fields = schema["properties"]
    assert (fields["height_mm"]["minimum"], fields["height_mm"]["maximum"]) == (1000, 2300)
    assert (fields["upper_arm_mm"]["minimum"], fields["upper_arm_mm"]["maximum"]) == (100, 600)
    joints = schema["$defs"]["JointRanges"]["properties"]
    wrist = joints["wrist_deviation_deg"]["prefixItems"]
    assert [(i["minimum"], i["maximum"]) for i in wrist] == [(-60, 60), (-60, 60)]
    for name, bound in (("height_mm", 999.9), ("height_mm", 2300.1)):
        with pytest.raises(ConfigError, match="1000 <= value <= 2300"):
            Subject(**{name: bound})
    Subject(height_mm=1000)
    Subject(height_mm=2300)
