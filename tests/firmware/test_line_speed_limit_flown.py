"""The low-wind line speed limit flown (WNCH_SPD_LW, firmware/flight_controller.py
``line_speed_limit``): bat_paper at 4 m/s in scale-1 turbulence, its own schedule, at
10 deg. With the limit at 0.2 m/s every command the plant receives is within it (the
firmware's mean wind stays under WNCH_LW_FROM); without it the same flight's law moves
the lines faster, so the limit is what bounds them."""

from __future__ import annotations

import numpy as np
from rig_files import REPO, fly_in_process, scenario_data

from tools.experiments.run_metrics import read_truth

GAINS = REPO / "tools/design/results/compare/gains/lqi-split-bat_paper.parm"
LOW_WIND = {"WNCH_SPD_LW": 0.2, "WNCH_LW_FROM": 5.0, "WNCH_LW_FULL": 7.0}


def _fly(out, extra):
    data = scenario_data(
        run={"duration": 60.0, "seed": 2},
        initial={"pitch": 10.0},
        vehicle={"file": str(REPO / "plant_sim/vehicles/bat_paper.toml")},
        wind={"mean_speed": 4.0, "turbulence_scale": 1.0},
        setpoints=[{"time": 0.0, "altitude": 150.0, "pitch": 10.0, "roll": 0.0}],
    )
    fly_in_process(out, GAINS, data, extra)
    return read_truth(out / "truth.csv"), read_truth(out / "firmware_log.csv")


def test_low_wind_limit_bounds_every_command_and_is_what_bounds_them(tmp_path):
    truth, fw = _fly(tmp_path / "limited", LOW_WIND)
    cmds = np.stack([truth[k] for k in ("ucmd_fore", "ucmd_aft_stbd", "ucmd_aft_port")], 1)
    winds = fw["wind_f"][np.isfinite(fw["wind_f"])]
    assert winds.max() < LOW_WIND["WNCH_LW_FROM"], winds.max()  # the flat part throughout
    assert np.abs(cmds).max() <= 0.2 + 1e-6, np.abs(cmds).max()
    assert np.abs(cmds).max() > 0.15  # the law used the room it had (not a held rig)
    free, _ = _fly(tmp_path / "free", {})
    cmds = np.stack([free[k] for k in ("ucmd_fore", "ucmd_aft_stbd", "ucmd_aft_port")], 1)
    assert np.abs(cmds).max() > 0.3, np.abs(cmds).max()
