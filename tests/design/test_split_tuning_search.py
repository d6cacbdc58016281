"""``lta tune-split``: the search behind SPLIT_TUNING. The table's own row (every multiplier
1) meets lta paper's targets at 4 m/s, and the old row there (TUNING's: the altitude
integral scale twice the table's, the pitch one x 8.3) misses them with the failures the
table's comment names (altitude settling and pitch recovery); the pick is the passing
candidate nearest the current row. A wind outside the envelope is one line, exit 2."""

from plant_sim.vehicle import load_vehicle
from tools import cli
from tools.design.envelope_design import SPLIT_TUNING, TUNING
from tools.design.split_tuning_search import change, search


def test_the_table_row_passes_and_the_old_row_fails_at_4_mps():
    old = (1.0, TUNING[4.0][1] / SPLIT_TUNING[4.0][1], TUNING[4.0][2] / SPLIT_TUNING[4.0][2])
    res = search(load_vehicle(), [4.0], [old, (1.0, 1.0, 1.0)])[4.0]
    failed, table = res["rows"]
    assert table["pass"], table
    assert not failed["pass"]
    assert any("altitude settling" in f for f in failed["failures"]), failed["failures"]
    assert any("pitch recovery" in f for f in failed["failures"]), failed["failures"]
    assert res["pick"] is table and change((1.0, 1.0, 1.0)) == 0.0


def test_wind_outside_the_envelope_one_line_exit_2(tmp_path, capsys):
    rc = cli.main(["tune-split", "--winds", "30", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "outside the envelope" in err and len(err.splitlines()) == 1


def test_the_shaping_layer_reaches_the_firmware_path_and_its_17_5_row_passes():
    """Through the firmware's path with step_shaping.parm's layer (0.15 m/s^2 and 0.75 deg/s
    at 17.5 m/s), the table's row overshoots the pitch (the stored 10.17 % against the 10 %
    target) and the shaping tuning's row (pitch integral scale x0.7) meets the targets;
    without the layer the same row flies another path (CTL_ALT_ACC 0.03), so another
    result."""
    from pathlib import Path

    from firmware.parameters import read_layers
    from tools.design.envelope_design import load_split_tuning

    here = Path(__file__).resolve().parents[2] / "tools/design/results/compare/shaping"
    layers = read_layers([here / "step_shaping.parm"], require=False)
    res = search(load_vehicle(), [17.5], [(1.0, 1.0, 1.0), (1.0, 1.0, 0.7)],
                 setpoint_path="firmware", layers=layers)[17.5]  # fmt: skip
    table, tuned = res["rows"]
    assert not table["pass"] and any("pitch overshoot" in f for f in table["failures"])
    assert 10.0 < table["overshoot_pct"][1] < 10.5, table
    assert tuned["pass"], tuned
    # the stored shaping tuning holds that row (0.7 of the table's pitch integral scale)
    row = load_split_tuning(here / "split_tuning.toml")[17.5]
    assert abs(row[2] - 0.7 * SPLIT_TUNING[17.5][2]) < 1e-9 and row[:2] == SPLIT_TUNING[17.5][:2]
    bare = search(load_vehicle(), [17.5], [(1.0, 1.0, 1.0)], setpoint_path="firmware")[17.5]
    assert bare["rows"][0]["settling_s"] != table["settling_s"]


def test_a_missing_params_layer_is_one_line_exit_2(tmp_path, capsys):
    rc = cli.main(["tune-split", "--winds", "17.5", "--setpoint-path", "firmware",
                   "--params", str(tmp_path / "none.parm"), "--out", str(tmp_path)])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "none.parm" in err and len(err.splitlines()) == 1, err
