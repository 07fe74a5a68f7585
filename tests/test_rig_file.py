"""Rig files: the built-in one, and clear refusals of broken ones."""

import pytest

from schemas.rig import builtin_rigs, load_rig, load_rig_file
from schemas.source import SourceError

TTP = load_rig_file("ttp")[2]


def write(tmp_path, text, name="rig.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_builtin_ttp_has_the_papers_values():
    rig = load_rig("ttp")
    assert "ttp" in builtin_rigs()
    assert rig.geometry.sting_sx_mm == 299.141
    assert rig.geometry.sting_tip_mm == 182.109
    assert (rig.mach.min, rig.mach.max) == (0.2, 1.3)
    assert (rig.pressure_bar.min, rig.pressure_bar.max) == (0.5, 1.2)


def test_every_unmeasured_value_is_marked_as_an_assumption():
    for line in TTP.splitlines():
        key = line.split("#")[0].strip()
        if any(
            key.startswith(k)
            for k in (
                "stroke_mm",
                "steps_per_mm",
                "max_speed",
                "max_accel",
                "backlash",
                "pot:",
                "theta_deg",
                "mobile_rail",
                "park:",
                # the collision envelope: only the section's length is in the paper
                "margin_mm",
                "floor_y_mm",
                "height_mm",
                "upstream_x_mm",
                "upper_wall_thickness_mm",
                "access_hole",
                "sting:",
                "body_of_revolution",
                "polygon_mm",
            )
        ):
            assert "ASSUMED" in line, line


def test_builtin_ttp_has_a_collision_envelope():
    c = load_rig("ttp").collision
    assert c is not None
    assert c.section.height_mm == 300 and c.section.length_mm == 850
    assert c.margin_mm == 3
    assert [p.name for p in c.parent] == ["parent fuselage", "parent pylon"]


def test_rig_by_path(tmp_path):
    path = write(
        tmp_path,
        TTP.replace("name: ttp", "name: ttp-long-sting").replace(
            "sting_tip_mm: 182.109", "sting_tip_mm: 250"
        ),
    )
    rig = load_rig(path)
    assert rig.name == "ttp-long-sting"
    assert rig.geometry.model_origin_offset_x_mm == pytest.approx(299.141 + 250 - 150)


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("backlash_mm: 0.02", "backlash_mm: -1", "axes.dx.backlash_mm: Input should be greater"),
        ("steps_per_mm: 200 ", "steps_per_mm: .nan ", "must be a finite number"),
        ("support_length_mm: 300", "support_lenght_mm: 300", "unknown key 'support_lenght_mm'"),
        ("theta_deg: {min: -15, max: 15}", "theta_deg: {min: 15, max: -15}", "must not exceed"),
        ("counts_per_mm: 180,", "counts_per_mm: 0,", "must not be zero"),
        ("x_min_mm: 260", "x_min_mm: 800", "x_min_mm must be below x_max_mm"),
        ("margin_mm: 3 ", "margin_mm: 0 ", "collision.margin_mm: Input should be greater than 0"),
        (
            "    polygon_mm:",
            "    body_of_revolution: {nose_x_mm: 0, length_mm: 1, "
            "nose_length_mm: 0, diameter_mm: 1}\n      polygon_mm:",
            "exactly one of",
        ),
        ("nose_length_mm: 45", "nose_length_mm: 5", "nose_length_mm=5 must be 0 or"),
        (
            "  sting_tip_mm: 182.109",
            "  sting_tip_mm: 182.109\n  sting_tip_mm: 182",
            "duplicate key",
        ),
    ],
)
def test_broken_rig_files_are_refused_with_a_line(tmp_path, old, new, expected):
    assert old in TTP
    path = write(tmp_path, TTP.replace(old, new, 1))
    with pytest.raises(SourceError) as info:
        load_rig(path)
    text = str(info.value)
    assert expected in text
    assert text.startswith(f"{path}:")
    line = int(text.split(":")[1])
    assert 1 < line <= TTP.count("\n") + 2


def test_missing_rig_names_the_builtins():
    with pytest.raises(SourceError, match="built-in rigs: ttp"):
        load_rig("no-such-rig")


def test_a_potentiometer_that_saturates_inside_the_stroke_is_refused(tmp_path):
    # 2000 counts at zero, 180 counts/mm: the ADC reaches 0 at -11 mm, the stroke goes to -50.
    path = write(tmp_path, TTP.replace("counts_at_zero: 10000,", "counts_at_zero: 2000,", 1))
    with pytest.raises(SourceError) as info:
        load_rig(path)
    assert str(info.value) == (
        f"{path}: inconsistent rig: dx potentiometer reads -7000 counts at the stroke end "
        "-50 mm, outside its 16-bit ADC range 0..65535"
    )
