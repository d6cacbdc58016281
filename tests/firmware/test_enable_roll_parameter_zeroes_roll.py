"""CTL_ENABLE_ROLL does what its table line says: 0 takes roll out as a controlled output
at every schedule point (the roll columns of Kp and Ki read zero, and the flight
controller then refuses a roll set-point); 1 (the default) leaves the schedule's own
columns. Checked on the committed lqi-split schedule, whose 20-25 m/s points control roll."""

import math

import numpy as np

from firmware.gain_schedule import GainSchedule
from firmware.parameters import read_parm
from firmware.state_layout import ROLL
from rig_files import REPO

GAINS = REPO / "tools" / "design" / "results" / "compare" / "lqi-split" / "gains.parm"


def test_enable_roll_zero_takes_roll_out_everywhere():
    params = read_parm(GAINS)
    on = GainSchedule({**params, "CTL_ENABLE_ROLL": 1.0})
    off = GainSchedule({**params, "CTL_ENABLE_ROLL": 0.0})
    _, kp_on, ki_on, _ = on.at(22.5, math.radians(7.0))
    assert np.abs(ki_on[:, ROLL]).max() > 0 and np.abs(kp_on[:, ROLL]).max() > 0
    for w in (4.0, 12.5, 22.5, 25.0):
        k1, kp1, ki1, x1 = on.at(w, math.radians(7.0))
        k0, kp0, ki0, x0 = off.at(w, math.radians(7.0))
        assert not np.any(kp0[:, ROLL]) and not np.any(ki0[:, ROLL])
        # nothing else changes: the state gain, the trim, altitude and pitch columns
        np.testing.assert_array_equal(k0, k1)
        np.testing.assert_array_equal(x0, x1)
        np.testing.assert_array_equal(ki0[:, :ROLL], ki1[:, :ROLL])


def test_enable_roll_absent_means_on():
    params = {k: v for k, v in read_parm(GAINS).items() if k != "CTL_ENABLE_ROLL"}
    _, _, ki, _ = GainSchedule(params).at(22.5, math.radians(7.0))
    assert np.abs(ki[:, ROLL]).max() > 0
