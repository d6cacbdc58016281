"""A vehicle's own split tuning (``load_split_tuning``, ``lta design --split-tuning``):
the numbers of the file are the ones the design uses (interpolated in wind between its
points by hand), and a bad file is refused with a message naming the file, the point and
what was expected."""

import math

import pytest

from tools.design.control_design import DesignError
from tools.design.envelope_design import (
    INTEGRAL_MAX,
    build_envelope_schedule,
    load_split_tuning,
    split_tuning,
)

GOOD = """
[[point]]
wind = 20.0
alpha = 0.2
altitude_integral = 0.5
pitch_integral = 1.0

[[point]]
wind = 10.0
alpha = 0.1
altitude_integral = 1.5
pitch_integral = 2.0
"""


def test_table_read_sorted_and_interpolated_by_hand(tmp_path):
    f = tmp_path / "t.toml"
    f.write_text(GOOD)
    table = load_split_tuning(f)
    assert list(table) == [10.0, 20.0]
    mid = split_tuning(12.5, table)  # a quarter of the way from 10 to 20
    assert mid["alpha"] == pytest.approx(0.125)
    assert mid["integral_max"]["altitude"] == pytest.approx(1.25 * INTEGRAL_MAX["altitude"])
    assert mid["integral_max"]["pitch"] == pytest.approx(1.75 * INTEGRAL_MAX["pitch"])
    # outside its winds the nearest point holds
    assert split_tuning(25.0, table)["alpha"] == pytest.approx(0.2)


def test_the_design_uses_the_file(tmp_path, vehicle):
    f = tmp_path / "t.toml"
    f.write_text(GOOD)
    s = build_envelope_schedule(vehicle, [12.5], "lqi-split", split_table=load_split_tuning(f))
    assert [d.extra["alpha"] for d in s] == pytest.approx([0.125] * len(s))
    default = build_envelope_schedule(vehicle, [12.5], "lqi-split")
    assert default[0].extra["alpha"] == pytest.approx(split_tuning(12.5)["alpha"])
    assert not math.isclose(default[0].extra["alpha"], 0.125)


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("not toml [", "not a readable TOML"),
        ("x = 1", "expected [[point]] tables"),
        ("[[point]]\nwind = 10\nalpha = 0.1\naltitude_integral = 1", "pitch_integral = None"),
        (
            "[[point]]\nwind = 10\nalpha = -0.1\naltitude_integral = 1\npitch_integral = 1",
            "point 1: alpha = -0.1, expected a number > 0",
        ),
        (GOOD + GOOD, "wind 20 m/s given twice"),
    ],
)
def test_bad_file_refused_naming_what_is_wrong(tmp_path, text, says):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(DesignError, match="bad.toml") as exc:
        load_split_tuning(f)
    assert says in str(exc.value)
    with pytest.raises(DesignError, match="not a readable"):
        load_split_tuning(tmp_path / "missing.toml")
