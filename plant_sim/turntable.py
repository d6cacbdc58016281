"""The base station's turntable: a slewing ring turned by a fourth ODrive drive (node 4).

The drive has the winches' state machine and watchdog (:class:`~plant_sim.drives.
DriveEmulator`): in IDLE its brake holds the ring. Its commanded motor speed, through the
gear (``[turntable] gear_ratio``, motor rev per turn of the base), is the rate the ring is
asked for; the ring follows it within its rate and acceleration limits (``rate_limit``,
``accel_limit``), once per control period::

    want = clip(rps / gear * 2 pi, -r_max, r_max)
    rate += clip(want - rate, -a_max dt, a_max dt)
    turn += rate dt

The heading of the base is its heading at the start (the trim's, into the scenario's wind)
plus ``turn``; the plant applies it to ``P_BASE_HEADING`` / ``P_WINCH_NED`` of its parameter
array (the winches turn with the base). The encoder counts motor revolutions from the
start: ``Pos_Estimate = turn / 2 pi * gear``, ``Vel_Estimate = rate / 2 pi * gear``
(clockwise seen from above = positive, as the heading).
"""

from __future__ import annotations

import math

from .drives import DriveEmulator

#: The firmware commands the turntable from a 10 Hz task: the watchdog allows a few lost
#: commands (the winches', commanded every 10 ms, allow 0.2 s).
WATCHDOG_S = 0.5


class Turntable:
    """The ring, its drive and its encoder.

    Parameters
    ----------
    heading0 : float
        Heading of the base at the start, rad clockwise from north.
    gear_ratio : float
        Motor revolutions per turn of the base.
    rate_limit, accel_limit : float
        The ring's rate (deg/s) and acceleration (deg/s^2) limits.
    node : int
        ODrive node id (a label: the plant addresses the drive by its DBC messages).
    """

    def __init__(
        self, heading0: float, gear_ratio: float, rate_limit: float, accel_limit: float, node: int
    ):
        self.heading0 = float(heading0)
        self.gear = float(gear_ratio)
        self.rate_max = math.radians(rate_limit)
        self.accel_max = math.radians(accel_limit)
        self.drive = DriveEmulator(node=node, watchdog_s=WATCHDOG_S)
        self.turn = 0.0  # rad from heading0
        self.rate = 0.0  # rad/s

    @classmethod
    def from_vehicle(cls, vehicle, heading0: float, node: int) -> Turntable:
        """The turntable of a vehicle file's ``[turntable]`` section."""
        t = vehicle.data["turntable"]
        return cls(heading0, t["gear_ratio"], t["rate_limit"], t["accel_limit"], node)

    @property
    def heading(self) -> float:
        """Heading of the base's x axis now, rad."""
        return self.heading0 + self.turn

    def step(self, t_s: float, dt: float) -> None:
        """Advance the drive's watchdog to ``t_s`` and the ring by one period ``dt`` (s)."""
        rps = self.drive.update(t_s)
        if rps == 0.0 and self.rate == 0.0:
            return  # at rest and asked for none: the steps below would add 0 to each
        want = min(self.rate_max, max(-self.rate_max, rps / self.gear * 2.0 * math.pi))
        dv = self.accel_max * dt
        self.rate += min(dv, max(-dv, want - self.rate))
        self.turn += self.rate * dt

    def encoder(self) -> tuple[float, float]:
        """(Pos_Estimate motor rev, Vel_Estimate motor rev/s)."""
        k = self.gear / (2.0 * math.pi)
        return self.turn * k, self.rate * k
