"""``lta soak --vehicle``: the lockstep soak flies the vehicle it is given. The plan (wind,
faults, commands) is the same for any vehicle, the scenario names the file absolutely, and
the flight starts at that vehicle's own trim: bat_paper's fore line at 150 m, 5 deg and 10
m/s carries several times bat35's (its lift-dominated force balance). A bad vehicle file is
one line, exit 2, before anything starts."""

from pathlib import Path

import numpy as np

from plant_sim.trim import trim
from plant_sim.vehicle import load_vehicle
from tools import cli
from tools.experiments.soak import run_lockstep_soak, soak_plan

ROOT = Path(__file__).resolve().parents[2]
BAT_PAPER = ROOT / "plant_sim/vehicles/bat_paper.toml"
GAINS = ROOT / "tools/design/results/compare/gains/lqi-split-bat_paper.parm"


def test_the_plan_is_the_same_but_for_the_vehicle_file():
    a, b = soak_plan(1.0, 3), soak_plan(1.0, 3, vehicle=str(BAT_PAPER))
    assert a["scenario"]["vehicle"]["file"] == ""
    assert Path(b["scenario"]["vehicle"]["file"]) == BAT_PAPER and Path(
        b["scenario"]["vehicle"]["file"]).is_absolute()  # fmt: skip
    b["scenario"]["vehicle"]["file"] = ""
    assert a == b


def test_the_soak_flies_the_vehicle_given(tmp_path):
    s = run_lockstep_soak(0.01, 1, tmp_path, gains=str(GAINS), vehicle=str(BAT_PAPER))
    assert s["error"] is None and Path(s["vehicle"]) == BAT_PAPER
    assert s["gains"] == str(GAINS)  # the summary names the schedule it flew
    first = (tmp_path / "truth.csv").read_text().splitlines()[:2]
    names, row = first[0].split(","), np.array(first[1].split(","), dtype=float)
    fore = row[names.index("tension_fore_N")]
    ref = trim(load_vehicle(BAT_PAPER), 10.0, 150.0, np.radians(5.0)).tension[0]
    other = trim(load_vehicle(), 10.0, 150.0, np.radians(5.0)).tension[0]
    assert abs(fore - ref) < 1e-3 * ref and ref > 2.0 * other, (fore, ref, other)


def test_a_bad_vehicle_file_is_one_line_exit_2(tmp_path, capsys):
    rc = cli.main(["soak", "--hours", "0.01", "--vehicle", str(tmp_path / "none.toml"),
                   "--out", str(tmp_path / "o")])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "none.toml" in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "o").exists()
