"""The control task's steady period, compiled: the estimator's steady period, the
set-point ramp and the control law in one call (``FlightController._steady_control``).

In a steady period (armed, holding or tracking, no failsafe holding the winches, the
estimator's inputs fresh, no feed-forward, governor, wind-scheduled speed limit or altitude
acceleration limit, the base at encoder zero) the control task is three pieces of
arithmetic with Python between them: :func:`firmware.estimator.steady_period`, the ramp of
``FlightController._ramp_setpoint`` (with its altitude leash, ``_alt_leashed``), and
:func:`firmware.controller.law_step_into`. :func:`control_period` makes the three one
call, each the same operations in the same order as its Python counterpart, and hands back
what the Python around them keeps (the leash's notice is said by the caller). The control
task in Python is its reference (``tests/firmware/test_steady_control_matches_the_task.py``).
"""

from __future__ import annotations

import numpy as np

from .controller import law_step_into
from .estimator import steady_period
from .jit import jit
from .state_layout import ZD


@jit
def _py_min(a, b):
    """Python's ``min(a, b)``: ``a`` unless ``b < a``."""
    return b if b < a else a


@jit
def _py_max(a, b):
    """Python's ``max(a, b)``: ``a`` unless ``b > a``."""
    return b if b > a else a


@jit
def ramp_move(sp, target, rate, dt):
    """One output's ramp step: ``max(-step, min(step, target - sp))``, step ``rate dt``."""
    step = rate * dt
    return _py_max(-step, _py_min(step, target - sp))


@jit
def control_period(
    consts, inputs, filtered, att_ref, pos_f, x, attach, winch, fresh, alt_ref, alt_meas, h,
    first, correct, gain, ea,
    sp0, sp1, sp2, target0, target1, target2, rate0, rate1, rate2, dt, leash, held,
    Kd, Kp, Ki, Ki_pinv, C, x0, u0, limits, integral, u_prev, Kw, imask, e_out, v_out, limited,
    commands,
):  # fmt: skip
    """One steady control period; returns (the estimator's four results, as
    :func:`steady_period` returns them; the set-points' three moves (each set-point is
    itself plus its move, its rate the move over ``dt``); the altitude set-point's speed;
    the leash held; whether the leash started to hold (its notice is due), the lag; the
    fraction of the error integrated).

    The estimator's arguments are :func:`steady_period`'s (the estimate: ``x``). The
    ramp is ``FlightController._ramp_setpoint``'s without the altitude acceleration
    limit: each output moves toward its target (``target*``, the pitch already under its
    ceiling) by at most ``rate* dt``; the altitude's move waits while the vehicle lags its
    set-point by more than ``leash`` in the move's direction (``held`` the leash's state,
    released below half the leash). The law is :func:`law_step_into` on ``x`` and the
    new set-points (its arguments but those); the commands it writes into ``u_prev`` are
    copied into ``commands`` (float64).
    """
    res = steady_period(consts, inputs, filtered, att_ref, pos_f, x, attach, winch, fresh,
                        alt_ref, alt_meas, h, first, correct, gain, ea)  # fmt: skip
    move = ramp_move(sp0, target0, rate0, dt)
    alt_speed = move / dt
    notice, lag = False, 0.0
    if move == 0.0 or leash <= 0.0:
        held = False
    else:
        lag = sp0 - (-x[ZD])
        if lag * move > 0.0 and abs(lag) > leash:
            if not held:
                held, notice = True, True
            move = 0.0
        elif abs(lag) < 0.5 * leash:
            held = False
    if move == 0.0:
        alt_speed = 0.0
    move0 = move
    move1 = ramp_move(sp1, target1, rate1, dt)
    move2 = ramp_move(sp2, target2, rate2, dt)
    alpha = law_step_into(Kd, Kp, Ki, Ki_pinv, C, x0, u0, limits, x, sp0 + move0,
                          sp1 + move1, sp2 + move2, integral, u_prev, Kw, imask, e_out, v_out,
                          limited)  # fmt: skip
    for j in range(commands.shape[0]):
        commands[j] = np.float64(u_prev[j])
    return (res[0], res[1], res[2], res[3], move0, move1, move2, alt_speed, held, notice, lag,
            alpha)  # fmt: skip


__all__ = ["control_period"]
