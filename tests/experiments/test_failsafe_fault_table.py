"""Every row of the failsafe table (tools/experiments/fault_table.py FAULT_TABLE, the
README's table), flown
in lockstep: the plant injects the fault from the row's scenario, and the firmware must
detect it with the rule the table names within the stated time, take that rule's action,
keep every tether taut and below the working limit (unless the fault is a tether's), and
have recovered from everything by the end of the run. And a scenario with an invalid fault
stops ``lta hil`` before anything starts."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from rig_files import DATA, REPO, session_params

from firmware.failsafe import rule_table
from firmware.parameters import read_layers, read_parm
from tools.experiments.fault_table import FAULT_START, FAULT_TABLE, run_case, run_table
from tools.experiments.turbulence import KEPT_GAINS, KEPT_LAYERS


@pytest.fixture(scope="module")
def gains(tmp_path_factory):
    g, _ = session_params(tmp_path_factory, DATA / "quantised_steps.toml")
    return read_parm(g)


def test_table_names_real_rules_and_their_actions():
    rules = rule_table()
    for case in FAULT_TABLE:
        for name in case.expect:
            assert name in rules, (case.name, name)
        if case.expect:
            # The action the table states is the firmware rule's own.
            assert {rules[n] for n in case.expect} == {case.action}, case.name
        else:
            assert case.action == "none"


# Rows the controller does not yet fly within the table's bounds on the gust-true plant
# (air-relative added mass with the fluid-acceleration force, helium inertia: issue 15):
# a tether goes slack (1 N in the bus delay; the slack rule fires in the 1-cos gust). Both
# passed on the plant before. Strict: the day the baseline flies them, the mark must go. The
# issue-15 controller (the split design with the governor) flies both: the test after these.
ON_THE_GUST_TRUE_PLANT = {
    "bus_delay": "issue 15: a line slack (1 N) while the bus is delayed, gust-true plant",
    "wind_eog": "issue 15: the 1-cos gust's fluid acceleration slackens the fore line",
}


def _row(case):
    why = ON_THE_GUST_TRUE_PLANT.get(case.name)
    marks = [pytest.mark.xfail(strict=True, reason=why)] if why else []
    return pytest.param(case, id=case.name, marks=marks)


@pytest.mark.parametrize("case", [_row(c) for c in FAULT_TABLE])
def test_fault_detected_acted_on_and_recovered(case, gains, tmp_path):
    _check_row(case, run_case(case, gains, tmp_path), gains, tmp_path)


#: The issue-15 controller as the turbulence envelope keeps it (``tools/README.md``): the
#: split LQ servo's schedule under its layers (the governor with its planned pay-out and its
#: load cells low-passed over 0.5 s, the anemometer fed forward, the high-wind pitch ceiling
#: and the stall guard), the list ``make soak`` flies.
SPLIT_WITH_GOVERNOR = (KEPT_GAINS, *KEPT_LAYERS)


@pytest.mark.parametrize(
    "case", [c for c in FAULT_TABLE if c.name in ON_THE_GUST_TRUE_PLANT], ids=lambda c: c.name
)
def test_rows_the_baseline_misses_flown_by_the_split_design_with_the_governor(
    case, gains, tmp_path
):
    """The rows the paper's design does not fly within the table's bounds on the gust-true
    plant (marked above) pass with the issue-15 controller: every check of the table."""
    params = {**gains, **read_layers(list(SPLIT_WITH_GOVERNOR), require=False)}
    # the layers are in force
    assert params["TG_ENABLE"] == 1 and params["TG_PLAN"] == 1 and params["SG_PITCH"] > 0
    _check_row(case, run_case(case, params, tmp_path), params, tmp_path)


def _check_row(case, row, gains, tmp_path):
    """The table's checks of one flown row (``gains``: the parameters it flew with)."""
    print(json.dumps({k: row[k] for k in ("fired", "detected_after_s", "recovered_after_s",
                                           "worst_tension_N", "min_tension_N",
                                           "altitude_excursion_m")}))  # fmt: skip
    assert not row["false_alarms_before"], row  # nothing fired before the fault
    if case.expect:
        assert row["detected_after_s"] is not None, row
        assert 0.0 <= row["detected_after_s"] <= case.within_s + 1e-6, row
        assert row["recovered_after_s"] is not None, row
    else:
        serious = {n for n in row["fired"].split(", ") if rule_table().get(n, "warn") != "warn"}
        assert serious <= {"none"}, row
    if not case.tether_fault:
        assert row["min_tension_N"] >= 50.0, row
        assert row["worst_tension_N"] <= gains.get("FS_TENS_MAX", 12000.0), row
    assert row["all_cleared"], row
    assert row["pass"], row["problems"]
    assert (tmp_path / f"{case.name}.png").stat().st_size > 10_000
    # The scenario written for the row is the one that flew: the fault at FAULT_START.
    text = (tmp_path / "scenario.toml").read_text()
    assert f"start = {FAULT_START!r}" in text and f'kind = "{case.fault["kind"]}"' in text


@pytest.mark.parametrize(
    "fault, words",
    [
        ('kind = "sensor_melt"\nstart = 1.0\nduration = 1.0', ["unknown", "sensor_melt"]),
        ('kind = "sensor_dropout"\ntarget = "imu"\nstart = 50.0\nduration = 1.0', ["start"]),
        ('kind = "wind_gust"\nstart = 1.0\nduration = 1.0\namplitude = "5 m/s"', ["amplitude"]),
    ],
)
def test_invalid_fault_stops_lta_hil_before_anything_starts(fault, words, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[run]\nduration = 10.0\n[wind]\nmean_speed = 8.0\n[[faults]]\n" + fault + "\n")
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "tools.cli", "hil", "--scenario", str(bad), "--out", str(out)],
        capture_output=True, text=True, timeout=120, cwd=REPO,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and "[[faults]] #1" in lines[0], lines
    for w in words:
        assert w in lines[0], lines[0]
    # Nothing was started: no gain schedule designed, no process output, no trace.
    assert not out.exists() or not any(out.iterdir())


def test_case_flown_again_into_its_folder_flies_the_new_parameters(gains, tmp_path):
    """A row flown a second time into the same folder with other parameters flies those
    (the per-case gains file is rewritten, not reused): the second run's file holds the
    new value, and the drive stall is detected when the new gain makes it."""
    case = next(c for c in FAULT_TABLE if c.name == "drive_stall")
    params = {**gains, **read_layers(list(SPLIT_WITH_GOVERNOR), require=False)}
    first = run_case(case, params, tmp_path)
    assert read_parm(tmp_path / "gains.parm")["TG_GAIN"] == params["TG_GAIN"] == 1.0
    slower = {**params, "TG_GAIN": 0.5}  # a gentler cap pays the stalled line out later
    second = run_case(case, slower, tmp_path)
    assert read_parm(tmp_path / "gains.parm")["TG_GAIN"] == 0.5
    assert second["detected_after_s"] > first["detected_after_s"]


def test_table_report_names_the_gain_schedule_and_the_layers_it_flew(tmp_path_factory, tmp_path):
    """``faults.md`` says which schedule the table flew (a stored result without it could
    not be told apart from another design's) and which layers over it."""
    g, _ = session_params(tmp_path_factory, DATA / "quantised_steps.toml")
    layer = tmp_path / "debug.parm"
    layer.write_text("SCHED_DEBUG 0\n")
    rows = run_table(tmp_path / "t", str(g), ["bus_junk"], progress=lambda s: None, layers=[layer])
    assert [r["case"] for r in rows] == ["bus_junk"]
    md = (tmp_path / "t" / "faults.md").read_text()
    assert f"Gain schedule: `{g}`." in md
    assert f"Parameter layers over the gains: `{layer}`." in md
