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
