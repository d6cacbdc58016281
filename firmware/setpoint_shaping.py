"""The altitude set-point's trajectory: a speed- and acceleration-limited move to the target.

Pure arithmetic on floats, no parameters or clock of its own (the firmware passes them), as
``firmware/controller.py``. :func:`shaped_step` is called once per control period.

Why an acceleration limit (``CTL_ALT_ACC``): the reference feed-forward
(``firmware/controller.py``) puts the law at the ramp's steady solution from the first
period of a climb. On the tethered shroud that solution is far from where the shroud is: a
climb at 0.5 m/s at 15 m/s of wind flies 18 m further downwind on lines 7.6 m longer
(``Mx``, ``tools/design/reference_feedforward.py``), so a ramp that starts at full speed
asks 3-5 m/s of line speed at once (Kv = Kd Mx + Mu is 6.2 / 10.3 / 10.3 m/s per m/s there),
unequal fore and aft: the winches saturate and the shroud pitches by 1 deg or more (the
design's linear model, the winch limits on: -2.3 / +2.9 deg), five times the 10 % band of
a 2 deg pitch step. The error the feed-forward leaves is driven by the set-point's
acceleration (Mx d2r/dt2), so bounding the acceleration bounds it: at 0.03 m/s^2 the same
model gives -0.26 / +0.39 deg, and a 10 m climb then takes 36 s instead of 20.

One step, with h the set-point, s its speed, H the target, v the speed limit, a the
acceleration limit, dt the period and ds = a dt (ArduPilot's ``sqrt_controller`` shape,
made exact for the discrete ramp: the fastest speed from which the set-point can still
stop at the target slowing by ds a period, never above v)::

    d      = H - h
    n      = (sqrt(1 + 8 |d| / (ds dt)) - 1) / 2         periods of ds it can shed in |d|
    s_want = sign(d) min(v, n ds, |d| / dt)
    s     <- s + clip(s_want - s, -ds, +ds)
    h     <- h + s dt

(from s = n ds, slowing by ds a period covers dt ds n (n + 1) / 2, this period's move
included). Where the target is within reach (|d| <= ds dt, |s| <= ds; or this period's
move would reach it) the set-point lands on it, at rest, so that the ramp is seen to be
over (the altitude integral, held while the set-point moves, runs again); that period
sheds at most 2 ds (the speed is a whole number of ds only by chance).
"""

from __future__ import annotations

import math

from .wind_schedule import high_wind_blend

#: The shaping's wind schedule, declared beside it (name, default, min, max, unit, text):
#: CTL_ALT_ACC and CTL_ATT_RAMP hold up to CTL_HW_FROM, the _HW values from CTL_HW_FULL on,
#: linear between (:func:`shaping_at`). A negative _HW value (the default, -1) is "the
#: same as the low-wind one": no schedule, the firmware as before. Why a schedule: at low
#: wind the shroud follows a step at full ramp rate without saturating its winches, at
#: high wind the stiffer tethers make the same ramp overshoot (the step test of ``lta
#: compare-designs --setpoint-path firmware``, tools/design/results/compare/shaping/).
PARAMETERS = (
    ("CTL_ALT_ACC_HW", -1.0, -1.0, 5.0, "m/s/s",
     "altitude set-point acceleration limit at high wind; < 0: as CTL_ALT_ACC"),
    ("CTL_ATT_RAMP_HW", -1.0, -1.0, 10.0, "deg/s",
     "pitch and roll set-point ramp rate at high wind; < 0: as CTL_ATT_RAMP"),
    ("CTL_HW_FROM", 12.5, 0.0, 40.0, "m/s", "wind above which the set-point shaping moves"),
    ("CTL_HW_FULL", 15.0, 0.1, 40.0, "m/s", "wind from which the shaping is the _HW values"),
)  # fmt: skip


def shaping_at(p, wind: float | None) -> tuple[float, float]:
    """(altitude acceleration limit m/s^2, attitude ramp rate deg/s) at the mean wind
    ``wind`` (m/s; None: no reading yet, the low-wind values) of a parameter set ``p``
    (``CTL_ALT_ACC``, ``CTL_ATT_RAMP`` and the schedule of :data:`PARAMETERS`).

    Examples
    --------
    >>> p = {"CTL_ALT_ACC": 0.0, "CTL_ATT_RAMP": 1.0, "CTL_ALT_ACC_HW": 0.15,
    ...      "CTL_ATT_RAMP_HW": 0.75, "CTL_HW_FROM": 12.5, "CTL_HW_FULL": 15.0}
    >>> shaping_at(p, 13.75)
    (0.075, 0.875)
    """
    acc, ramp = p["CTL_ALT_ACC"], p["CTL_ATT_RAMP"]
    acc_hw, ramp_hw = p["CTL_ALT_ACC_HW"], p["CTL_ATT_RAMP_HW"]
    if acc_hw < 0.0 and ramp_hw < 0.0:
        return acc, ramp
    lo, hi = p["CTL_HW_FROM"], p["CTL_HW_FULL"]
    return (
        acc if acc_hw < 0.0 else high_wind_blend(acc, acc_hw, wind, lo, hi),
        ramp if ramp_hw < 0.0 else high_wind_blend(ramp, ramp_hw, wind, lo, hi),
    )


def shaped_step(position: float, speed: float, target: float, speed_max: float,
                accel_max: float, dt: float) -> tuple[float, float]:  # fmt: skip
    """One period of the speed- and acceleration-limited set-point: (move, speed').

    Parameters
    ----------
    position : float
        The set-point now (h).
    speed : float
        Its speed now (s), per second.
    target : float
        Where it goes (H).
    speed_max : float
        v (> 0), per second.
    accel_max : float
        a (> 0), per second squared.
    dt : float
        The period, s (> 0).

    Returns
    -------
    move : float
        The change of the set-point this period (h' - h).
    speed : float
        Its speed after the period (s'), per second: move / dt.

    Examples
    --------
    From rest, 10 m short, at most 1 m/s and 0.5 m/s^2, 0.5 s: the speed grows by a dt.

    >>> shaped_step(0.0, 0.0, 10.0, 1.0, 0.5, 0.5)
    (0.125, 0.25)
    """
    d = target - position
    reach = accel_max * dt  # ds
    if abs(d) <= reach * dt and abs(speed) <= reach:
        return d, 0.0  # lands, at rest: the ramp is over
    shed = 0.5 * (math.sqrt(1.0 + 8.0 * abs(d) / (reach * dt)) - 1.0)
    want = math.copysign(min(speed_max, shed * reach, abs(d) / dt), d)
    speed = speed + max(-reach, min(reach, want - speed))
    move = speed * dt
    if move * d > 0.0 and abs(move) >= abs(d):
        return d, 0.0  # this period reaches it (at most ds dt away from rest)
    return move, speed


__all__ = ["PARAMETERS", "shaped_step", "shaping_at"]
