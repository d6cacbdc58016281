"""``truth.csv`` and ``firmware_log.csv`` keep their rows in memory between flushes and
write a simulated second's rows at once: while the run goes on the files on disk hold
every row up to the last flush (a killed process leaves its logs up to the last second),
and after it every row, each once, in order (``tests/data/short.toml``, 2.5 s)."""

import pytest
from rig_files import DATA

from firmware.parameters import read_parm
from plant_sim.scenario import load_scenario
from tools.rig.closed_loop import run_in_process

SHORT = DATA / "short.toml"


@pytest.fixture(scope="module")
def params(rig_params):
    gains, rig = rig_params(SHORT)
    return {**read_parm(gains), **read_parm(rig)}


def times(path) -> list[float]:
    lines = path.read_text().splitlines()[1:]
    return [float(line.split(",", 1)[0]) for line in lines]


def test_rows_on_disk_at_each_second_and_all_at_the_end(params, tmp_path):
    seen = {}

    def on_period(k, _):
        if k in (150, 230):  # mid-second: the files hold the rows up to the last flush
            seen[k] = (times(tmp_path / "truth.csv"), times(tmp_path / "firmware_log.csv"))

    run_in_process(load_scenario(SHORT), params, tmp_path, duration=2.5, on_period=on_period,
                   tap_bus=False)  # fmt: skip
    for k, last_flush in ((150, 1.0), (230, 2.0)):
        truth, fw = seen[k]
        # the plant flushes after its row of the second's first period, the firmware
        # before its row of that tick
        assert truth == pytest.approx([i * 0.01 for i in range(int(last_flush * 100) + 1)])
        assert fw == pytest.approx([i * 0.01 for i in range(int(last_flush * 100))])
    truth, fw = times(tmp_path / "truth.csv"), times(tmp_path / "firmware_log.csv")
    assert truth == pytest.approx([i * 0.01 for i in range(250)])
    assert fw == pytest.approx([i * 0.01 for i in range(250)])
