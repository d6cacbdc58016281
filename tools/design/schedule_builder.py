"""Gain schedule across the wind envelope: trim and design per wind speed, written as the
firmware's ``SCH<p>_*`` parameters (and the rig's calibration) in ``.parm`` files.

Tuning per point (:data:`TUNED`): the Davison eps and Penttinen-Koivo p of each point come
from the search of :mod:`tools.design.tuning` (``lta design --schedule --tune``; on the nonlinear
plant with the discrete firmware controller, the paper's test: from the trim at 150 m and
5 deg, steps to 160 m and 10 deg, a +2 m/s wind step), unless eps and p are given. Between
the table's wind speeds each number is interpolated linearly (eps in log), outside it the
nearest entry is used; roll (a third output) keeps the core's default.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from firmware.parameters import (
    MAX_SCHEDULE_POINTS,
    N_OUT,
    reference_names,
    schedule_names,
)
from plant_sim.trim import Trim, trim
from plant_sim.vehicle import P_BASE_HEADING, P_WINCH_NED, Vehicle
from tools.design.control_design import Design, bryson_weights, design
from tools.design.linearise import linearise

log = logging.getLogger("schedule")
DEFAULT_WINDS = (4.0, 6.0, 8.0, 10.0, 12.5, 15.0, 17.5, 20.0, 22.5, 25.0)
OUTPUT_INDEX = {"altitude": 0, "pitch": 1, "roll": 2}

#: Tuned ((eps_altitude, eps_pitch) 1/s, (p_altitude, p_pitch)) per wind speed (m/s), found
#: by ``lta design --schedule --tune`` (tools/design/tuning.py) at 150 m, 10 deg; see
#: tools/design/tuning.py for the objective and constraints. Pasted from its tuned_table.py.
# BEGIN TUNED
TUNED: dict[float, tuple[tuple[float, float], tuple[float, float]]] = {
    4.0: ((0.21, 0.75), (0.0, 0.4)),
    6.0: ((0.1344, 0.56), (0.0, 0.2)),
    8.0: ((0.27, 1.2054), (1.0, 0.45)),
    10.0: ((0.18, 0.9), (1.1, 0.15)),
    12.5: ((0.08, 1.26), (0.15, 0.4)),
    15.0: ((0.0446, 0.06), (0.4, 0.8)),
    17.5: ((0.05, 0.08), (0.4, 0.9)),
    20.0: ((0.12, 0.02), (1.0, 1.0)),
    22.5: ((0.0625, 0.12), (0.45, 1.35)),
    25.0: ((0.0446, 0.12), (0.4, 1.3)),
}
#: The search's best worst-case 2 % settling time (s) per wind speed, with those values.
TUNED_SEARCH: dict[float, float] = {
    4.0: 14.01,
    6.0: 21.53,
    8.0: 21.4,
    10.0: 35.87,
    12.5: 23.57,
    15.0: 51.29,
    17.5: 49.94,
    20.0: 44.47,
    22.5: 46.77,
    25.0: 50.13,
}
# END TUNED


def tuned_eps_p(wind: float, outputs=("altitude", "pitch"), table=None):
    """(eps, p) lists for ``outputs`` at a wind speed (m/s) from the tuned table
    (default :data:`TUNED`; linear in wind, eps in log; nearest entry outside). Outputs the
    table does not hold (roll), or an empty table, give the core's defaults."""
    from tools.design.control_design import DEFAULT_EPS, DEFAULT_P

    table = TUNED if table is None else table
    eps = [DEFAULT_EPS[o] for o in outputs]
    p = [DEFAULT_P[o] for o in outputs]
    if not table:
        return eps, p
    ws = np.array(sorted(table))
    e_tab = np.array([table[w][0] for w in ws], float)
    p_tab = np.array([table[w][1] for w in ws], float)
    for i, name in enumerate(outputs):
        j = {"altitude": 0, "pitch": 1}.get(name)
        if j is None:
            continue
        eps[i] = float(np.exp(np.interp(wind, ws, np.log(e_tab[:, j]))))
        p[i] = float(np.interp(wind, ws, p_tab[:, j]))
    return eps, p


def build_schedule(
    vehicle: Vehicle,
    winds=DEFAULT_WINDS,
    altitude: float = 150.0,
    pitch: float = math.radians(10.0),
    outputs=("altitude", "pitch", "roll"),
    dt: float = 0.01,
    progress=None,
    tuning=None,
    roll_out_from: float | None = None,
    **design_kw,
) -> list[Design]:
    """One design per wind speed (m/s) at the given altitude (m) and pitch (rad).

    Without ``eps`` and ``p`` in ``design_kw`` each point takes its eps and p from the tuned
    table (``tuning``: None for :data:`TUNED`, a dict of the same form, or False for the
    core's defaults), see :func:`tuned_eps_p`. Roll, if among the outputs, is left out at
    the points whose loop with it decays too slowly (:data:`ROLL_MIN_DECAY`) and from
    ``roll_out_from`` m/s on (default :data:`ROLL_OUT_FROM`; ``math.inf`` keeps it).
    """
    roll_out_from = ROLL_OUT_FROM if roll_out_from is None else float(roll_out_from)
    if len(winds) > MAX_SCHEDULE_POINTS:
        raise ValueError(f"at most {MAX_SCHEDULE_POINTS} schedule points, got {len(winds)}")
    out = []
    for i, w in enumerate(winds):
        tr = trim(vehicle, float(w), altitude, pitch)
        kw = dict(design_kw)
        if tuning is not False and "eps" not in kw and "p" not in kw:
            kw["eps"], kw["p"] = tuned_eps_p(float(w), tuple(outputs), tuning)
        if w >= SURGE_WEIGHT_FROM and "Q" not in kw:
            kw["lin"] = linearise(tr)
            kw["Q"], kw["R"] = bryson_weights(kw["lin"], {"surge_velocity": SURGE_MAX})
        with_roll = "roll" in outputs and len(outputs) > 1
        if with_roll and w >= roll_out_from:
            d = _without_roll(tr, outputs, dt, kw, {"wind_from": roll_out_from})
        else:
            d = design(tr, outputs=outputs, dt=dt, **kw)
            if with_roll and (decay := closed_loop_decay(d)) < ROLL_MIN_DECAY:
                d = _without_roll(tr, outputs, dt, kw, {"decay_with_roll": decay})
        out.append(d)
        if progress:
            progress(i + 1, len(winds), w)
    return out


#: From this wind speed (m/s) on, the schedule's points weight the surge velocity u with a
#: largest deviation of SURGE_MAX (m/s) instead of the core's 0.5 m/s. At high wind the
#: surge pendulum and the altitude loop swing the shroud up and down wind at 2-3 m/s with
#: every winch near its limit; the lines unload as they pay out and the shroud departs in
#: yaw and roll together. Flown 150 s in Dryden turbulence at scale 0.5 after a pitch
#: set-point of 8 deg (5 seeds), the worst roll at 17.5 / 21 / 25 m/s was 43 / 51 / 43 deg
#: with 0.5 m/s and 11 / 15 / 14 deg with 0.2 m/s; at 4 and 8 m/s the two agree within a
#: degree; at 13 and 15 m/s the heavier weight does not help (one of three seeds at 15 m/s
#: rolled over with it), so those points keep the core's weights, as does the 8 m/s point
#: the paper's figures come from.
SURGE_WEIGHT_FROM = 17.5
SURGE_MAX = 0.2

#: Slowest closed-loop decay rate (1/s) a point must have to keep roll as an output. Roll
#: acts through the slow sway / yaw modes (G(0)'s roll row is small), and at low wind the
#: LQR's slowest pole (-0.019 /s at 4 m/s) sits so close to the roll integral's that the
#: Davison separation fails: the square design is unstable at 4 m/s (even with eps 0.01 /s)
#: and decays at only 0.005 /s at 6 m/s. Flown in Dryden turbulence at scale 0.5 for 10 min
#: (``lta turbulence``), those two rolled up to 14 deg and slackened an aft line 23 % and
#: 5 % of the time, where the altitude-pitch design held every line above 240 N; at 8 m/s
#: (0.009 /s) and above, the square design held the lines as well. So a point keeps roll
#: only if its loop decays faster than a 133 s time constant.
ROLL_MIN_DECAY = 0.0075

#: From this wind speed (m/s) on, the schedule's points leave roll out (altitude and pitch
#: only), whatever their decay. One differential input, the aft lines, serves roll, yaw and
#: sway, and the roll integral holds the roll level where the lines would bring the shroud
#: back over the winches: after a drive stall during a climb (the fault table's case; the
#: stalled aft line stopped 0.3-0.8 m short of the other) the shroud kept 3-4 deg of yaw and
#: crabbed sideways, 40 m in a minute, until it departed in roll and yaw (the 6 h soak's
#: seed 3 at 25 m/s). Flown 150 s in turbulence (scale 0.5, seeds 1-3) from 5 deg with that
#: stall during a 12 m climb, the schedule with roll lost the shroud in 3 / 3 / 2 / 2 of 3
#: flights at 17.5 / 20 / 22 / 24 m/s, without it in none. Without the stall (pitch ceiling
#: off, 5-7 deg, 13-24.5 m/s) the two rolled alike, within 12 deg.
ROLL_OUT_FROM = 17.5


def closed_loop_decay(d: Design) -> float:
    """The slowest decay rate (1/s) of a design's closed loop: -max Re of the continuous
    eigenvalues, or of the discrete ones' logarithms over dt if that is smaller."""
    cont = -float(np.max(np.real(d.eig_closed)))
    disc = -float(np.log(np.max(np.abs(d.eig_closed_discrete)))) / d.dt
    return min(cont, disc)


def _without_roll(tr, outputs, dt, kw, why: dict) -> Design:
    """The same point designed without the roll output (its eps and p entries dropped);
    ``why`` (the slow decay with roll, or the wind it is left out from) goes in its extra."""
    keep = [j for j, o in enumerate(outputs) if o != "roll"]
    kw2 = dict(kw)
    for key in ("eps", "p"):
        v = kw2.get(key)
        if v is not None and np.ndim(v) > 0 and len(v) == len(outputs):
            kw2[key] = [v[j] for j in keep]
    d = design(tr, outputs=tuple(outputs[j] for j in keep), dt=dt, **kw2)
    if "decay_with_roll" in why:
        log.warning(
            "%g m/s: roll left out of this schedule point (closed loop with roll decays at "
            "%.4f /s, below %g /s); altitude and pitch only",
            d.wind_speed, why["decay_with_roll"], ROLL_MIN_DECAY,
        )  # fmt: skip
    else:
        log.info("%g m/s: roll left out (from %g m/s on)", d.wind_speed, why["wind_from"])
    d.extra["roll_left_out"] = dict(why)
    return d


def schedule_params(designs: list[Design]) -> dict[str, float]:
    """The firmware's schedule parameters for these designs (roll column zero when the
    design has no roll output), with each point's reference feed-forward gains
    (``tools/design/reference_feedforward.py``)."""
    from tools.design.reference_feedforward import reference_gains

    params: dict[str, float] = {"SCH_COUNT": float(len(designs))}
    for p, d in enumerate(designs):
        ref = reference_names(p)
        for group, gain in zip(("KA", "KV"), reference_gains(d), strict=True):
            params.update(zip(ref[group], gain.ravel(), strict=True))
        names = schedule_names(p)
        kp = np.zeros((3, N_OUT))
        ki = np.zeros((3, N_OUT))
        for j, name in enumerate(d.output_names):
            kp[:, OUTPUT_INDEX[name]] = d.Kp[:, j]
            ki[:, OUTPUT_INDEX[name]] = d.Ki[:, j]
        params[names["wind"][0]] = d.wind_speed
        params[names["pitch"][0]] = math.degrees(d.pitch)  # one value: a schedule over wind
        params.update(zip(names["K"], np.asarray(d.Kd).ravel(), strict=True))
        params.update(zip(names["KP"], kp.ravel(), strict=True))
        params.update(zip(names["KI"], ki.ravel(), strict=True))
        params.update(zip(names["X0"], np.asarray(d.x0).ravel(), strict=True))
    return {k: float(v) for k, v in params.items()}


def rig_params(vehicle: Vehicle, tr: Trim, sensor_noise: bool = True) -> dict[str, float]:
    """The rig's calibration: drum, gear and limits from the vehicle file, the line length
    at each encoder's zero (the plant's drives start their encoders at zero: the lengths of
    the trim ``tr`` the run starts at), and the tether geometry (attachments, the winches
    turned to the base heading of ``tr``'s wind, E A) from which the estimator checks the
    encoders' lengths. Noise-free (simulated) sensors stand still in steady flight, which
    no real sensor does: without noise the firmware's freeze check is off (``FS_FRZ_TMO``
    0)."""
    w = vehicle.data["winch"]
    out = {
        "WNCH_DRUM_R": w["drum_radius"],
        "WNCH_GEAR": w["gear_ratio"],
        "WNCH_SPD_MAX": w["speed_limit"],
        "WNCH_ACC_MAX": w["accel_limit"],
        "WNCH_TAU": w["time_constant"],
        "FS_TENS_MAX": min(100000.0, 0.8 * vehicle.data["tethers"]["working_load"]),
        "TETH_EA": vehicle.tether_ea,
        # the turntable: its gear and the ring's limits, and the heading at encoder zero
        # (the plant's drive counts from the trim's heading, into the scenario's wind)
        "TT_GEAR": vehicle.data["turntable"]["gear_ratio"],
        "TT_RATE_MAX": vehicle.data["turntable"]["rate_limit"],
        "TT_ACC_MAX": vehicle.data["turntable"]["accel_limit"],
        "TT_HEAD0": math.degrees(float(tr.params[P_BASE_HEADING])),
    }
    attach = vehicle.attach_points
    winch_ned = tr.params[P_WINCH_NED : P_WINCH_NED + 9].reshape(3, 3)
    for i in range(3):
        out[f"WNCH_LEN0_{i + 1}"] = float(tr.state[12 + i])
        for j, axis in enumerate("XYZ"):
            out[f"TETH_ATT{i + 1}_{axis}"] = float(attach[i, j])
        for j, axis in enumerate("NED"):
            out[f"WNCH_POS{i + 1}_{axis}"] = float(winch_ned[i, j])
    if not sensor_noise:
        out["FS_FRZ_TMO"] = 0.0
    return out
