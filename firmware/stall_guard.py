"""Stall guard: past a pitch limit, the fore line is reeled in against the aft lines.

Pure arithmetic, no I/O (as ``firmware/controller.py`` and ``firmware/tension_governor.py``);
its parameters (``SG_*``) are declared here, beside the function, and registered in
``firmware/parameters.py``'s table. The firmware calls :func:`stall_guard` once per control
period on the control law's three line speed commands (m/s, positive pays line out:
fore, aft starboard, aft port), before the minimum-tension governor::

    e      = theta - SG_PITCH                      (deg; the estimated pitch)
    d      = SG_GAIN e                             if e > 0, else no change at all
    u_fore = u_fore - d,   u_aft = u_aft + d / 2   (the collective, their mean, kept)
    u      = clip(u, -v_max, v_max)

Why: the law is linear about trims of 3-10 deg, and past the stall (``alpha_stall`` 14 deg
in both vehicle files) its answers are not the shroud's. On bat_paper (lift-dominated, the
paper's 4 m/s lift transition) in the soak's turbulence at 7.7-8.8 m/s, the pitch ran
through the stall from 10 to 40 deg in 20 s while the altitude loop, seeing the shroud sink
with its lift gone, paid the fore line out faster than the aft ones: the differential that
raises the nose. The guard is the envelope protection a fly-by-wire law has at its angle of
attack limit: outside the linear range, the nose-down differential wins over the law's
other aims, in proportion to how far past the limit the pitch is, and the law's integral is
told what was sent (:func:`firmware.tension_governor.hand_back`), so it does not wind up
against the guard. It acts on the pitch, not the angle of attack: the firmware measures no
flow angle, and on the tethered shroud the two differ by the flight path's angle, small
next to the stall margin. SG_PITCH -1 (the default) is off: the firmware's commands are
then bit for bit as without it.
"""

from __future__ import annotations

import math

import numpy as np

#: The guard's parameters: (name, default, minimum, maximum, unit, description, integer).
PARAMETERS = (
    ("SG_PITCH", -1.0, -1.0, 45.0, "deg",
     "pitch above which the stall guard reels the fore line in against the aft (-1: off)",
     False),
    ("SG_GAIN", 0.1, 0.0, 2.0, "(m/s)/deg",
     "the stall guard's line differential per degree of pitch above SG_PITCH", False),
)  # fmt: skip


def stall_guard(u, pitch_rad: float, limit_deg: float, gain: float, speed_limit: float):
    """The line speed commands ``u`` (fore, aft starboard, aft port; m/s) with the stall
    guard's nose-down differential for an estimated pitch ``pitch_rad``; ``u`` itself (the
    same object) when the guard is off (``limit_deg`` < 0) or the pitch is at or under
    ``limit_deg``. The fore line is reeled in by ``gain`` (m/s per degree) times the excess,
    each aft line paid out by half of it, and the result clipped to +-``speed_limit``."""
    if limit_deg < 0.0:
        return u
    excess = math.degrees(float(pitch_rad)) - limit_deg
    if not excess > 0.0:  # also a NaN pitch: no action on a reading the failsafes own
        return u
    d = gain * excess
    out = np.array(u, dtype=np.asarray(u).dtype, copy=True)
    out[0] -= d
    out[1] += 0.5 * d
    out[2] += 0.5 * d
    return np.clip(out, -speed_limit, speed_limit).astype(out.dtype)


__all__ = ["PARAMETERS", "stall_guard"]
