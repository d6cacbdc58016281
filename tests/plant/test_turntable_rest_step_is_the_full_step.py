"""The turntable's step at rest (no speed asked, the ring still) returns at once
(``plant_sim/turntable.py``); the ring's rate and turn are then the bits the full step's
arithmetic (the module docstring's three lines) gives, through starts, stops, reversals,
a command of -0.0 and the drive's watchdog dropping it to IDLE."""

import math
import random
import struct

from plant_sim.drives import AXIS_STATE_CLOSED_LOOP_CONTROL
from plant_sim.turntable import Turntable


def _bits(v: float) -> bytes:
    return struct.pack("<d", v)


def _full_step(rate, turn, rps, gear, r_max, a_max, dt):
    want = min(r_max, max(-r_max, rps / gear * 2.0 * math.pi))
    dv = a_max * dt
    rate += min(dv, max(-dv, want - rate))
    return rate, turn + rate * dt


def test_rest_step_is_the_full_step():
    rng = random.Random(4)
    ring = Turntable(0.3, 120.0, 2.0, 1.0, node=4)
    ring.drive.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 0.0)
    rate, turn, dt = ring.rate, ring.turn, 0.01
    rests = 0
    for k in range(6000):
        t = k * dt
        if k % 40 == 0 and k < 5000:  # commands every 0.4 s, then none: the watchdog
            rps = rng.choice([0.0, -0.0, 0.0, 0.5, -0.5, 3.0, -3.0, 1e-9])
            ring.drive.set_input_vel(rps, t)
        rps_in_force = ring.drive.update(t)  # the step's own update at t asks the same
        rests += rps_in_force == 0.0 and ring.rate == 0.0
        ring.step(t, dt)
        rate, turn = _full_step(rate, turn, rps_in_force, ring.gear, ring.rate_max,
                                ring.accel_max, dt)  # fmt: skip
        assert (_bits(ring.rate), _bits(ring.turn)) == (_bits(rate), _bits(turn)), k
    assert rests > 1000 and turn != 0.0  # the ring rested often and turned between
