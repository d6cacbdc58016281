"""Equilibrium (trim) of the tethered shroud at a given wind, altitude, pitch and roll.

Unknowns: the horizontal position (x, y), the heading psi and the three unstretched
tether lengths; equations: the six body loads (forces and moments about the CG) are zero,
with the body at rest, the winches stopped and the wind steady. Altitude, pitch and roll are
the set-points (roll is the one lateral degree of freedom the three tethers leave free).

It is solved in two stages:

1. *Rigid-tether statics*: the tether forces are sum T_i e_i, linear in the tensions T_i,
   which are allowed to be negative. For a pose (x, y, psi) the best T comes from linear
   least squares of the six balances; the pose is then found by Levenberg-Marquardt on
   the remaining imbalance. The tethers' weight and drag are in the loads. A negative T_i
   means that tether would have to push: there is no equilibrium, and the message says
   which tether and by how much.
2. *Full model*: from stage 1, the unstretched lengths are the unknowns and the loads come
   from :func:`plant_sim.dynamics.body_loads`, the same code the simulator runs (elastic
   tethers with their weight and drag).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares, root

from . import vehicle as vp
from .dynamics import body_loads, loads_report, rotation_body_to_ned, winch_position_ned
from .errors import TrimError
from .state import LU0, N_STATE, N_WIND, PHI, PSI, TETHER_NAMES, THETA, WIND_MEAN, XN, YE, ZD
from .vehicle import Vehicle

# Residual tolerance of a converged trim: net force and net moment about the CG.
FORCE_TOL = 1e-3  # N
MOMENT_TOL = 1e-3  # N m
# N: a trim with a tether below this is refused (the line would be slack or would have to
# push). Not the firmware's slack threshold FS_TENS_MIN (50 N), which flight keeps above.
TRIM_MIN_TENSION_N = 10.0
MAX_ATTITUDE = math.radians(30.0)  # rad: the coefficient curves are not data beyond this


@dataclass
class Trim:
    """An equilibrium of the plant; ``state`` and ``wind`` are ready for the integrator."""

    vehicle: Vehicle
    params: np.ndarray
    state: np.ndarray
    wind: np.ndarray
    wind_speed: float
    altitude: float
    pitch: float
    roll: float
    tension: np.ndarray
    length: np.ndarray
    alpha: float
    residual: np.ndarray

    def to_dict(self) -> dict:
        x = self.state
        return {
            "vehicle": self.vehicle.name,
            "wind_speed_mps": self.wind_speed,
            "altitude_m": self.altitude,
            "pitch_deg": math.degrees(self.pitch),
            "roll_deg": math.degrees(self.roll),
            "yaw_deg": math.degrees(x[PSI]),
            "position_ned_m": [float(x[XN]), float(x[YE]), float(x[ZD])],
            "angle_of_attack_deg": math.degrees(self.alpha),
            "tethers": {
                name: {
                    "unstretched_length_m": float(x[LU0 + i]),
                    "stretched_length_m": float(self.length[i]),
                    "tension_N": float(self.tension[i]),
                }
                for i, name in enumerate(TETHER_NAMES)
            },
            "residual_force_N": [float(v) for v in self.residual[:3]],
            "residual_moment_Nm": [float(v) for v in self.residual[3:]],
            "tolerance": {"force_N": FORCE_TOL, "moment_Nm": MOMENT_TOL},
        }


def steady_wind(wind_speed: float) -> np.ndarray:
    """Wind input of the model for a steady mean wind (no turbulence), m/s."""
    wind = np.zeros(N_WIND)
    wind[WIND_MEAN] = wind_speed
    return wind


def _pose_state(xn, ye, psi, altitude, pitch, roll, lengths) -> np.ndarray:
    x = np.zeros(N_STATE)
    x[XN], x[YE], x[ZD] = xn, ye, -altitude
    x[PHI], x[THETA], x[PSI] = roll, pitch, psi
    x[LU0 : LU0 + 3] = lengths
    return x


def _tether_geometry(x, prm):
    """Unit vectors (shroud to winch, NED), lever arms (body) and lengths of the tethers."""
    rot = rotation_body_to_ned(x[PHI], x[THETA], x[PSI])
    e = np.empty((3, 3))
    ell = np.empty(3)
    attach = prm[vp.P_ATTACH : vp.P_ATTACH + 9].reshape(3, 3)
    for i in range(3):
        d = np.array(winch_position_ned(i, prm)) - (x[XN : ZD + 1] + rot @ attach[i])
        ell[i] = np.linalg.norm(d)
        e[i] = d / ell[i]
    return rot, e, attach, ell


def trim(
    vehicle: Vehicle,
    wind_speed: float,
    altitude: float,
    pitch: float,
    roll: float = 0.0,
    *,
    wind_from: float = 0.0,
    shear_exponent: float = 0.143,
    reference_height: float | None = None,
) -> Trim:
    """Find the equilibrium at a mean wind (m/s, at ``reference_height``; default: at the
    shroud's altitude), altitude (m), pitch and roll (rad).

    Raises
    ------
    TrimError
        When no equilibrium exists: a tether would have to push, a tension would pass the
        working load, the altitude is not reachable, or the solver finds no balance.
    """
    for name, val in (("wind speed", wind_speed), ("altitude", altitude), ("pitch", pitch)):
        if not math.isfinite(val):
            raise TrimError(f"{name}: expected a finite number, got {val}")
    if wind_speed < 0:
        raise TrimError(f"wind speed: expected >= 0 m/s, got {wind_speed}")
    if not 0 < altitude <= 2000:
        raise TrimError(f"altitude: expected 0 < h <= 2000 m, got {altitude}")
    if abs(pitch) > MAX_ATTITUDE or abs(roll) > MAX_ATTITUDE:
        raise TrimError(
            f"pitch {math.degrees(pitch):.1f} deg / roll {math.degrees(roll):.1f} deg: "
            f"unreachable, outside the range of the aerodynamic model "
            f"(|angle| <= {math.degrees(MAX_ATTITUDE):.0f} deg)"
        )
    prm = vehicle.params(
        reference_height=altitude if reference_height is None else reference_height,
        shear_exponent=shear_exponent,
        wind_from=wind_from,
    )
    wind = steady_wind(wind_speed)
    # Stage 1 loads: everything but the tethers' elasticity (their weight and drag stay in:
    # a rolled trim's lateral balance is sensitive to them).
    free = prm.copy()
    free[vp.P_EA] = 0.0
    loads = np.empty((4, 6))
    tension = np.empty(3)
    length = np.empty(3)

    # Stage 1: rigid tethers, tensions as unknowns.
    def external_loads(xn, ye, psi, roll_now=roll):
        x = _pose_state(xn, ye, psi, altitude, pitch, roll_now, np.zeros(3))
        x[LU0 : LU0 + 3] = _tether_geometry(x, prm)[3]  # weight of the tethers as laid out
        body_loads(x, wind, free, loads, tension, length)
        return x, loads.sum(axis=0)

    def tether_matrix(x):
        """Columns: body force and moment per newton of each tether's tension."""
        rot, e, attach, _ = _tether_geometry(x, prm)
        g = np.empty((6, 3))
        for i in range(3):
            fb = rot.T @ e[i]
            g[:3, i] = fb
            g[3:, i] = np.cross(attach[i], fb)
        return g

    def rigid_statics(z, roll_now=roll):
        """Pose (x/h, y/h, psi) -> (tensions that best balance it, residual loads kN)."""
        x, f_ext = external_loads(z[0] * altitude, z[1] * altitude, z[2], roll_now)
        g = tether_matrix(x)
        t = np.linalg.lstsq(g, -f_ext, rcond=None)[0]
        return t, (g @ t + f_ext) / 1e3

    x_guess, f0 = external_loads(0.0, 0.0, wind_from)
    up = -(rotation_body_to_ned(roll, pitch, wind_from) @ f0[:3])[2]  # net upward force, N
    if up <= TRIM_MIN_TENSION_N:
        raise TrimError(
            f"no equilibrium at wind {wind_speed} m/s, altitude {altitude} m, pitch "
            f"{math.degrees(pitch):.1f} deg: buoyancy and lift minus weight is {up:.0f} N, "
            "so the tethers (which only pull) cannot hold the shroud up"
        )
    drift = math.atan2(math.hypot(f0[0], f0[1]), up)  # tether inclination from vertical
    z0 = [-math.tan(drift) * math.cos(wind_from), -math.tan(drift) * math.sin(wind_from), wind_from]
    # Continuation in roll (steps of at most 1 deg from the symmetric trim): a rolled trim
    # drifts far sideways, out of reach of a guess made at zero roll.
    z = np.array(z0)
    n_roll = max(1, math.ceil(abs(math.degrees(roll))))
    for k in range(1, n_roll + 1):
        roll_k = roll * k / n_roll
        z = least_squares(
            lambda zz, rk=roll_k: rigid_statics(zz, rk)[1], z, method="lm", xtol=1e-15, ftol=1e-15
        ).x
    t_rigid, res1 = rigid_statics(z)
    if np.max(np.abs(res1)) > 1e-6:
        raise TrimError(
            f"no equilibrium at wind {wind_speed} m/s, altitude {altitude} m, pitch "
            f"{math.degrees(pitch):.1f} deg, roll {math.degrees(roll):.1f} deg: no position "
            f"and heading balance the loads with the tethers (residual {np.max(np.abs(res1)):.2g}"
            " kN)"
        )
    xn, ye, psi = z[0] * altitude, z[1] * altitude, z[2]
    for i, name in enumerate(TETHER_NAMES):
        if t_rigid[i] < TRIM_MIN_TENSION_N:
            verb = "push" if t_rigid[i] < 0 else "go slack"
            raise TrimError(
                f"no equilibrium at wind {wind_speed} m/s, altitude {altitude} m, pitch "
                f"{math.degrees(pitch):.1f} deg, roll {math.degrees(roll):.1f} deg: the "
                f"{name} tether would have to {verb} (tension {t_rigid[i]:.0f} N)"
            )

    # Stage 2: the full model, unstretched lengths as unknowns.
    ea = vehicle.tether_ea
    width = prm[vp.P_SLACK]
    x1 = _pose_state(xn, ye, psi, altitude, pitch, roll, np.zeros(3))
    _, _, _, ell = _tether_geometry(x1, prm)
    s = t_rigid / ea
    strain = s - width * width / (4 * s)  # inverse of the smoothed tension law
    lu0 = ell / (1 + strain)

    def stage2(z):
        x = _pose_state(z[0], z[1], z[2], altitude, pitch, roll, z[3:])
        body_loads(x, wind, prm, loads, tension, length)
        return loads.sum(axis=0) / np.array([1, 1, 1, 10, 10, 10.0])

    sol2 = root(
        stage2, np.concatenate([[xn, ye, psi], lu0]), method="hybr", options={"xtol": 1e-14}
    )
    x = _pose_state(*sol2.x[:3], altitude, pitch, roll, sol2.x[3:])
    rep = loads_report(x, wind, prm)
    residual = rep["total"]
    if np.max(np.abs(residual[:3])) > FORCE_TOL or np.max(np.abs(residual[3:])) > MOMENT_TOL:
        raise TrimError(
            f"no equilibrium at wind {wind_speed} m/s, altitude {altitude} m: the elastic "
            f"model does not balance (residual {np.max(np.abs(residual)):.3g}; "
            f"{sol2.message.strip()})"
        )
    work = vehicle.get("tethers", "working_load")
    for i, name in enumerate(TETHER_NAMES):
        if rep["tension"][i] < TRIM_MIN_TENSION_N:
            raise TrimError(f"no equilibrium: the {name} tether is slack at trim")
        if rep["tension"][i] > work:
            raise TrimError(
                f"wind {wind_speed} m/s is outside what the vehicle can hold at {altitude} m: "
                f"the {name} tether would carry {rep['tension'][i]:.0f} N, above its working "
                f"load {work:.0f} N"
            )
    return Trim(
        vehicle=vehicle,
        params=prm,
        state=x,
        wind=wind,
        wind_speed=wind_speed,
        altitude=altitude,
        pitch=pitch,
        roll=roll,
        tension=rep["tension"],
        length=rep["length"],
        alpha=rep["alpha"],
        residual=residual,
    )


def trim_for_scenario(vehicle, scenario) -> Trim:
    """The trim a scenario starts at: its initial altitude, pitch and roll in its mean wind
    (direction, shear, reference height)."""
    w = scenario.wind
    return trim(
        vehicle,
        w.mean_speed,
        scenario.altitude,
        scenario.pitch,
        scenario.roll,
        wind_from=w.from_direction,
        shear_exponent=w.shear_exponent,
        reference_height=w.reference_height,
    )


def altitude_slope(tr: Trim, step: float = 2.0, **trim_kw) -> np.ndarray:
    """d x_trim / d altitude (18,): the equilibrium's state per metre of climb at the same
    local wind speed, pitch and roll, by central differences of :func:`trim` over
    ``altitude +- step`` m (``trim_kw`` as given to the trim: wind direction, shear).

    The schedule's wind axis is the anemometer's, the wind at the shroud, so the climb is
    taken at a fixed local wind (``reference_height`` the altitude): the shear's share of a
    climb reaches the firmware through the anemometer and the wind axis, not through this.
    What moves is the downwind position and the line lengths (the tethers keep about their
    elevation, so the shroud climbs along them) and z (-1 per m); the attitude is held by
    construction and the velocities and line speeds are zero.
    """
    lo = trim(tr.vehicle, tr.wind_speed, tr.altitude - step, tr.pitch, tr.roll, **trim_kw)
    hi = trim(tr.vehicle, tr.wind_speed, tr.altitude + step, tr.pitch, tr.roll, **trim_kw)
    return (hi.state - lo.state) / (2.0 * step)
