"""``lta soak --stop-at S``: the start of a long soak's plan, flown alone. The plan's draws
depend on its hours (the wind walk is drawn before the faults), so a 0.1 h soak is not the
beginning of a 1 h one; ``--stop-at`` cuts the 1 h plan itself: the same wind, faults and
commands up to S, nothing after it, and no fault without 30 s of flight after its end (as
the plan's own end). A stop outside the plan is one line and exit 2."""

from pathlib import Path

import pytest

from tools import cli
from tools.experiments.soak import plan_until, run_lockstep_soak, soak_plan


def test_the_cut_plan_is_the_long_plans_start():
    full = soak_plan(1.0, 1)
    short = soak_plan(600.0 / 3600.0, 1)
    cut = plan_until(full, 600.0)
    # the short plan is not the long one's start (why the option exists)
    assert short["faults"] != [f for f in full["faults"] if f["start"] < 600.0]
    assert cut["scenario"]["run"]["duration"] == 600.0
    assert cut["scenario"]["wind"]["steps"] == [w for w in full["scenario"]["wind"]["steps"]
                                                 if w["time"] < 600.0]  # fmt: skip
    assert cut["commands"] == [c for c in full["commands"] if c["time"] < 600.0]
    assert cut["faults"] == full["faults"][:2]  # 72.81 s and 521.36 s, 10 s each
    assert len(cut["faults"]) == len(cut["scenario"]["faults"]) >= 1
    assert full["scenario"]["run"]["duration"] == 3600.0  # the plan given is not changed


def test_a_fault_without_room_to_recover_is_left_out():
    """As the plan's own end leaves 30 s after a fault's end: seed 1's altimeter fault
    (521.36-531.36 s) is kept with a stop at 561.4 s and left out at 561.3 s, though it
    has ended there."""
    full = soak_plan(1.0, 1)
    assert full["faults"][1]["case"] == "altimeter_nan"
    assert len(plan_until(full, 561.4)["faults"]) == 2
    kept = plan_until(full, 561.3)
    assert [f["case"] for f in kept["faults"]] == ["bus_reorder"]
    assert len(kept["scenario"]["faults"]) == 1


def test_the_flight_stops_there(tmp_path):
    s = run_lockstep_soak(1.0, 1, tmp_path, stop_at=30.0, log_rate=10.0)
    assert s["error"] is None and s["hours"] == pytest.approx(30.0 / 3600.0)
    assert s["plan_hours"] == 1.0
    rows = (tmp_path / "truth.csv").read_text().splitlines()
    assert float(rows[-1].split(",")[0]) == pytest.approx(30.0, abs=0.2)


@pytest.mark.parametrize("stop", ["0", "3601", "nan"])
def test_a_stop_outside_the_plan_is_one_line_exit_2(tmp_path, capsys, stop):
    rc = cli.main(["soak", "--hours", "1", "--stop-at", stop, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "--stop-at" in err and len(err.splitlines()) == 1, err
    assert not Path(tmp_path / "o").exists()
