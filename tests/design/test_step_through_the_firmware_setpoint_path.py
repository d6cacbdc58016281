"""The step test flown through the firmware's set-point path (``SetpointPath``, what
``lta compare-designs --setpoint-path firmware`` flies): the set-points the controller
is given move as the firmware's ramps move them, against hand kinematics (pitch at
CTL_ATT_RAMP: 5 deg in 10 s; the altitude from rest at CTL_ALT_ACC with no cruise:
10 m in 2 sqrt(10 / a) s), the metrics are still taken from the moment of the step, and
without a path the set-points step (the paper's test, as before)."""

import math
from pathlib import Path

import numpy as np
import pytest

from firmware.parameters import BY_NAME, read_parm
from firmware.setpoint_shaping import shaping_at
from plant_sim.trim import trim
from tools.design.envelope_design import flight_settings, split_lqi_design
from tools.design.linearise import linearise
from tools.design.nonlinear_check import SetpointPath, StepScenario, closed_loop_nonlinear

WIND = 12.5
SHAPING_LAYER = Path(__file__).parents[2] / "tools/design/results/compare/shaping/step_shaping.parm"


@pytest.fixture(scope="module")
def design(vehicle):
    tr = trim(vehicle, WIND, 150.0, math.radians(5.0))
    return split_lqi_design(tr, lin=linearise(tr)), tr


def test_path_of_a_split_design_is_the_firmware_parameters_it_is_flown_with(design):
    d, _ = design
    p = SetpointPath.from_params(flight_settings(d))
    assert (p.alt_rate, p.alt_accel, p.leash, p.ref_ff) == (0.5, 0.03, 5.0, 1.0)
    assert p.att_rate == pytest.approx(math.radians(0.5))
    # a value the set does not hold is the firmware's default
    assert SetpointPath.from_params({}).alt_accel == 0.0


def test_path_of_a_shaping_scheduled_on_the_wind_is_the_blend_at_the_steps_wind():
    layer = read_parm(SHAPING_LAYER)
    low, mid, high = (SetpointPath.from_params(layer, w) for w in (8.0, 13.75, 20.0))
    # by hand from the layer: (0, 1 deg/s) to 12.5 m/s, (0.15, 0.75 deg/s) from 15
    assert (low.alt_accel, mid.alt_accel, high.alt_accel) == pytest.approx((0.0, 0.075, 0.15))
    assert np.degrees([low.att_rate, mid.att_rate, high.att_rate]) == pytest.approx(
        [1.0, 0.875, 0.75]
    )
    # the same as the firmware's own (one source: firmware.setpoint_shaping.shaping_at)
    p = {**{n: BY_NAME[n].default for n in BY_NAME}, **layer}
    assert (mid.alt_accel, math.degrees(mid.att_rate)) == pytest.approx(shaping_at(p, 13.75))


def test_setpoints_follow_the_ramps_and_the_metrics_start_at_the_step(design, vehicle):
    d, tr = design
    sc = StepScenario(wind_speed=WIND, t_disturbance=None, duration=60.0)
    path = SetpointPath(0.5, math.radians(0.5), alt_accel=0.03)
    r = closed_loop_nonlinear(d, sc, start=tr, vehicle=vehicle, setpoint_path=path)
    t, sp = r["t"], r["setpoint"]
    pitch = np.degrees(sp[:, 1])
    assert pitch[0] == pytest.approx(5.0 + 0.5 * 0.01)  # one period of the ramp
    assert t[np.argmax(pitch >= 10.0 - 1e-9)] == pytest.approx(10.0 - 0.01, abs=0.011)
    rate = np.diff(sp[:, 0]) / 0.01
    assert rate.max() <= 0.5 + 1e-9
    arrive = t[np.argmax(sp[:, 0] >= 160.0)]
    assert arrive == pytest.approx(2.0 * math.sqrt(10.0 / 0.03), abs=0.2)  # 36.5 s
    # measured from the step: the altitude is not in its 2 % band (0.2 m) before its
    # set-point is (10 m - 0.2 m from rest at 0.03 m/s^2: after 31 s)
    assert r["metrics"]["altitude"]["settling_time"] > 31.0
    stepped = closed_loop_nonlinear(d, sc, start=tr, vehicle=vehicle)
    np.testing.assert_array_equal(stepped["setpoint"][0], sc.targets)


def test_every_setpoint_path_the_cli_offers_has_its_line_in_the_report():
    from tools.design.compare_designs import PATH_NOTE
    from tools.design.design_cli import SETPOINT_PATHS

    assert tuple(PATH_NOTE) == SETPOINT_PATHS
