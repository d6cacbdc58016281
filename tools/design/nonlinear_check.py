"""The design check on the nonlinear plant: the 18-state plant of :mod:`plant_sim` (RK4 at
5 ms, :func:`plant_sim.integrator.rk4_step_into`, the step behind ``rk4_step``) in closed
loop with the firmware's discrete controller core (:class:`firmware.controller.
MultivariablePI`, float32, at the design's loop period), with the *true* state as the
measurement and no CAN in between. The CAN / lockstep rehearsal (``lta sim``) is separate;
this is what the tuning search and ``lta paper`` run.

Scenario (the paper's Section VI, :class:`StepScenario`)
-------------------------------------------------------
* The run starts at the trim of (wind, altitude 150 m, pitch 5 deg), the winches stopped,
  the controller armed bumplessly (its integral preloaded, as the firmware's ``_bumpless``
  does, so that the first command is zero with the set-point equal to the measured outputs).
* At ``t_step`` (0 s) the set-points step together: altitude +10 m, pitch to 10 deg (a 5 deg
  step; 10 deg stays below the 14 deg stall of the default vehicle, a step 10 -> 15 deg
  would cross it). No set-point ramp (the firmware's CTL_*_RAMP is not applied here: a
  step is the harder case and the paper's).
* At ``t_disturbance`` (300 s) the disturbance: a step of +2 m/s in the **mean wind** at the
  reference height (the trim altitude, 150 m), sheared by the vehicle's power law at the
  shroud's altitude; no turbulence (as ``plant_sim/scenarios/paper.toml``).

Gain scheduling
---------------
Given one :class:`tools.design.control_design.Design` the gains are fixed. Given several (a
schedule), they are turned into the firmware's ``SCH<p>_*`` parameters
(:func:`tools.design.schedule_builder.schedule_params`) and followed by the firmware's own
:class:`firmware.schedule_follower.ScheduleFollower` (its first-order filter, time constant
``WIND_FILTER_TC`` 10 s, updated every ``SCHEDULE_PERIOD`` 1 s, and the interpolation of
:class:`firmware.gain_schedule.GainSchedule`) on the **true** mean wind at the reference
height, with the firmware's bumpless :meth:`MultivariablePI.set_gains`. The only
difference from the firmware is the measurement: the true wind instead of the
anemometer's noisy reading at the shroud's altitude.

Metrics (:func:`loop_metrics`)
------------------------------
Per output, :func:`tools.design.control_design.step_metrics` over [t_step, t_disturbance):
rise time (10-90 %), 2 % settling time, overshoot and final error; the recovery time after
the disturbance (:func:`tools.experiments.run_metrics.recovery_time`: the time after t_disturbance
until altitude stays within 0.2 m and pitch within 0.1 deg of their final values, the mean
of the last 10 % of the run); the minimum and maximum tether tension (every control
period); the peak winch line speed (the plant's winch state, m/s) and the peak command; the
share of the run with a command on its speed limit; and the slack flag: some tension below
:data:`tools.experiments.run_metrics.SLACK_TENSION_N` (50 N, the firmware's FS_TENS_MIN default).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace

import numpy as np
import scipy.linalg

from firmware.controller import (
    MultivariablePI,
    lowpass_coefficient,
    pi_step_into,
    wind_feedforward_gain,
)
from firmware.gain_schedule import GainSchedule
from firmware.parameters import BY_NAME
from firmware.schedule_follower import SCHEDULE_PERIOD, WIND_FILTER_TC, ScheduleFollower
from firmware.setpoint_shaping import PARAMETERS as SHAPING_PARAMETERS
from firmware.setpoint_shaping import shaped_step, shaping_at
from firmware.state_layout import OUTPUT_C  # (altitude, pitch, roll) = (-z, theta, phi)
from plant_sim.dynamics import body_loads, make_workspace
from plant_sim.integrator import DEFAULT_STEP, rk4_step_into
from plant_sim.state import LU0, N_STATE, PHI, S0, THETA, WIND_MEAN, ZD
from plant_sim.trim import Trim, trim
from plant_sim.vehicle import Vehicle, load_vehicle
from tools.design.control_design import Design, DesignError, step_metrics
from tools.design.envelope_design import discrete_decay, steady_state_map
from tools.design.linearise import wind_input
from tools.design.reference_model import (
    ReferenceModel,
    ReferenceModelError,
    TrimAnchoredReference,
    deviation_inputs,
    equilibrium,
    reference_gain,
    smoothstep,
)
from tools.design.schedule_builder import schedule_params
from tools.experiments.run_metrics import RECOVERY_BAND, SLACK_TENSION_N, recovery_time

#: A run is stopped as diverged beyond these deviations from the set-point.
DIVERGED_ALTITUDE = 60.0  # m
DIVERGED_ANGLE = math.radians(30.0)  # rad (pitch or roll): outside the aerodynamic model
OUTPUTS3 = ("altitude", "pitch", "roll")


@dataclass(frozen=True)
class StepScenario:
    """The paper's Section VI test (defaults): SI units, angles in rad.

    Attributes
    ----------
    wind_speed : mean wind at the reference height (the initial altitude), m/s
    altitude : initial (trim) altitude, m
    pitch : initial (trim) pitch, rad (5 deg)
    altitude_step : altitude set-point step, m (+10)
    pitch_target : pitch set-point after the step, rad (10 deg)
    t_step : time of the simultaneous set-point steps, s
    t_disturbance : time of the wind step, s (None: no disturbance)
    wind_step : size of the mean-wind step, m/s (+2)
    duration : run length, s
    """

    wind_speed: float = 8.0
    altitude: float = 150.0
    pitch: float = math.radians(5.0)
    altitude_step: float = 10.0
    pitch_target: float = math.radians(10.0)
    t_step: float = 0.0
    t_disturbance: float | None = 300.0
    wind_step: float = 2.0
    duration: float = 400.0

    @property
    def targets(self) -> np.ndarray:
        """Set-points after the step: (altitude m, pitch rad, roll rad)."""
        return np.array([self.altitude + self.altitude_step, self.pitch_target, 0.0])

    @property
    def initial_outputs(self) -> np.ndarray:
        return np.array([self.altitude, self.pitch, 0.0])

    def to_dict(self) -> dict:
        d = asdict(self)
        d["pitch_deg"] = math.degrees(d.pop("pitch"))
        d["pitch_target_deg"] = math.degrees(d.pop("pitch_target"))
        return d


@dataclass(frozen=True)
class SetpointPath:
    """The firmware's set-point path, for a step test flown as the firmware flies an
    operator's step (``FlightController._ramp_setpoint``): the altitude set-point moves at
    ``alt_rate`` m/s with the acceleration limit ``alt_accel`` m/s^2 (0: none,
    :func:`firmware.setpoint_shaping.shaped_step`) and waits beyond ``leash`` m of lag
    (0: off), pitch and roll move at ``att_rate`` rad/s, and with ``ref_ff`` > 0 the
    reference feed-forward (the schedule's Ka, Kv times ``ref_ff``) is on and each
    output's integral is held while its set-point moves. The metrics are still taken
    against the step's targets from the moment of the step: the path is the controller's
    reference filter (a two-degree-of-freedom controller's), not a later command."""

    alt_rate: float
    att_rate: float
    alt_accel: float = 0.0
    leash: float = 0.0
    ref_ff: float = 0.0

    @classmethod
    def from_params(cls, values: dict | None = None, wind: float | None = None) -> SetpointPath:
        """The path of a parameter set (CTL_ALT_RAMP, CTL_ATT_RAMP deg/s, CTL_ALT_ACC,
        CTL_ALT_LEASH, CTL_REF_FF and the shaping's wind schedule, CTL_*_HW, at the mean
        wind ``wind`` m/s, as the firmware's ``shaping_at``), the firmware's defaults for
        what it does not hold."""
        v = {
            name: float(BY_NAME[name].default)
            for name in (
                "CTL_ALT_RAMP",
                "CTL_ATT_RAMP",
                "CTL_ALT_ACC",
                "CTL_ALT_LEASH",
                "CTL_REF_FF",
                *(row[0] for row in SHAPING_PARAMETERS),
            )
        }
        v.update({k: float(x) for k, x in (values or {}).items() if k in v})
        alt_accel, att_ramp = shaping_at(v, wind)
        return cls(v["CTL_ALT_RAMP"], math.radians(att_ramp), alt_accel, v["CTL_ALT_LEASH"],
                   v["CTL_REF_FF"])  # fmt: skip

    def step(self, sp, speed: float, goal, altitude: float, dt: float):
        """One period: the set-point ``sp`` (3,) moved toward ``goal`` in place; returns
        (the rates (3,), the altitude set-point's speed)."""
        rates = [0.0, 0.0, 0.0]
        for i in range(3):
            if i == 0 and self.alt_accel > 0.0:
                move, speed = shaped_step(sp[0], speed, goal[0], self.alt_rate,
                                          self.alt_accel, dt)  # fmt: skip
            else:
                lim = (self.alt_rate if i == 0 else self.att_rate) * dt
                move = max(-lim, min(lim, goal[i] - sp[i]))
                if i == 0:
                    speed = move / dt  # as the firmware keeps it (_ramp_setpoint)
            if i == 0 and self.leash > 0.0 and move != 0.0:
                lag = sp[0] - altitude
                if lag * move > 0.0 and abs(lag) > self.leash:
                    move, speed = 0.0, 0.0
            rates[i] = move / dt
            sp[i] += move
        return rates, speed


#: The reference's model: "linear", the schedule point's (what a firmware could run), or
#: "plant", the nonlinear plant itself (:class:`PlantReference`: a study of the bound, the
#: model exact).
REFERENCE_MODELS = ("linear", "plant")


@dataclass(frozen=True)
class ModelReference:
    """The step flown through a model-following reference (a two-degree-of-freedom law,
    :mod:`tools.design.reference_model`): at the step the controller starts a reference
    model, the linear plant of the schedule point at the step's wind and target pitch
    closed by a fast state feedback (a discrete LQR decaying at ``speed`` times the
    design's own slowest closed-loop decay, on Bryson's weights without the sensor-noise
    budget, plus the outputs' deviations weighted by 1 / ``alt_dev``^2 (m) and
    1 / ``pitch_dev_deg``^2 (deg): the pitch kept near its path), aimed at the model's
    equilibrium of a set-point moved from the old to the new one in ``ramp_s`` s
    (:func:`tools.design.reference_model.smoothstep`; 0: at once), its commands within
    ``speed_share`` of the winch speed limit and ``accel_share`` of the acceleration
    limit; with ``trims`` the reference is anchored at the schedule's trims
    (:class:`tools.design.reference_model.TrimAnchoredReference`). ``model`` "plant": the
    reference is the nonlinear plant itself under the same fast feedback, toward the
    schedule's trims (:class:`PlantReference`), the bound of a perfect model.
    The law in force then acts on the deviation from the reference alone, its command the
    reference's plus its own. The metrics are still taken against the step's targets from
    the moment of the step.

    Raises
    ------
    DesignError
        A non-positive or non-finite speed or share, or a share above 1 (one line, naming
        the input).
    """

    speed: float = 2.0
    speed_share: float = 0.8
    accel_share: float = 0.5
    trims: bool = True
    alt_dev: float = 1.0
    pitch_dev_deg: float = 0.3
    ramp_s: float = 20.0
    model: str = "linear"
    wind_scale: float = 1.0

    def __post_init__(self):
        if self.model not in REFERENCE_MODELS:
            raise DesignError(f"reference model model: expected one of "
                              f"{', '.join(REFERENCE_MODELS)}, got {self.model!r}")  # fmt: skip
        if not (isinstance(self.ramp_s, int | float) and math.isfinite(self.ramp_s)
                and self.ramp_s >= 0):  # fmt: skip
            raise DesignError(f"reference model ramp_s: expected a time >= 0 s, got "
                              f"{self.ramp_s!r}")  # fmt: skip
        for name in ("speed", "speed_share", "accel_share", "alt_dev", "pitch_dev_deg",
                     "wind_scale"):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    math.isfinite(v) and v > 0):  # fmt: skip
                raise DesignError(f"reference model {name}: expected a number > 0, got {v!r}")
        for name in ("speed_share", "accel_share"):
            if getattr(self, name) > 1.0:
                raise DesignError(f"reference model {name}: expected a share 0..1 of the winch "
                                  f"limit, got {getattr(self, name)!r}")  # fmt: skip


def model_reference(designs: Sequence[Design], sched: GainSchedule, mr: ModelReference,
                    wind: float, y_start, target, plant=None):  # fmt: skip
    """The reference of a step from the outputs ``y_start`` to ``target`` (3,) at the mean
    wind ``wind``: the model of the design nearest (wind, target pitch), started at its
    own equilibrium of ``y_start`` and aimed at that of ``target``; with ``mr.trims`` its
    state moved onto the schedule's trims (x0 at the wind and the reference's pitch, the
    model's Nx for the altitude off the layers' altitude) and the line-length rate of that
    correction fed to the winches. ``plant`` (x, params, wind (11,), plant step): what
    the "plant" model starts from (:class:`PlantReference`)."""
    d = min(designs, key=lambda x: (abs(x.wind_speed - wind), abs(x.pitch - target[1])))
    idx = [OUTPUTS3.index(o) for o in d.output_names]
    c = OUTPUT_C[idx]
    ys, yt = np.asarray(y_start, float)[idx], np.asarray(target, float)[idx]
    phi, gam = d.Ad, d.Bd  # the design's own ZOH sampling at its period
    decay = discrete_decay(d)
    dev = np.array([mr.alt_dev, math.radians(mr.pitch_dev_deg), math.radians(1.0)])[: len(idx)]
    q = d.Q + c.T @ np.diag(1.0 / dev**2) @ c
    try:
        k = reference_gain(phi, gam, q, d.R, d.dt, mr.speed * decay)
        x_a, u_a = equilibrium(d.A, d.B, c, d.x0, d.u0, ys)
        x_b, u_b = equilibrium(d.A, d.B, c, d.x0, d.u0, yt)
        nx = steady_state_map(d.A, d.B, c)[0]
    except (ReferenceModelError, DesignError) as exc:
        raise DesignError(f"reference model at {d.wind_speed:g} m/s: {exc}") from None
    model = ReferenceModel(phi, gam, k, d.x0, d.u0, speed_limit=mr.speed_share * d.speed_limit,
                           accel_limit=mr.accel_share * d.accel_limit, dt=d.dt)  # fmt: skip
    model.start(x_a, u_a)
    # the target moves with the smoothed set-point, once a period
    model.set_path(x_a, u_a, x_b, u_b, mr.ramp_s)
    if not mr.trims:
        return TrimAnchoredReference(model, c, nx, d.y0)
    if len(sched.layers) < 2:
        raise DesignError("reference model: anchoring it at the trims needs a schedule over "
                          "pitch (layers); this one has a single layer")  # fmt: skip
    alt = nx[:, 0]

    def x_trim(y):  # the schedule's trim at the reference's pitch, moved to its altitude
        x0 = np.asarray(sched.at(wind, float(y[1]))[3], float)
        return x0 + alt * (y[0] - d.altitude)

    if mr.model == "plant":
        gains = []
        for e in (x for x in designs if x.wind_speed == d.wind_speed):
            qe = e.Q + e.C.T @ np.diag(1.0 / dev[: e.C.shape[0]] ** 2) @ e.C
            gains.append((e.pitch, reference_gain(e.Ad, e.Bd, qe, e.R, e.dt,
                                                  mr.speed * discrete_decay(e))))  # fmt: skip
        x, prm, w, h = plant
        w = np.asarray(w, float).copy()
        w[WIND_MEAN] *= mr.wind_scale
        return PlantReference(x, prm, w, d.dt, h, gains, x_trim, np.asarray(y_start, float),
                              np.asarray(target, float), mr, mr.speed_share * d.speed_limit,
                              mr.accel_share * d.accel_limit)  # fmt: skip

    g = np.zeros((3, N_STATE))
    h = np.zeros((N_STATE, N_STATE))
    for i in range(3):
        g[i, LU0 + i] = 1.0  # a line's length rate is its winch's speed
        h[S0 + i, LU0 + i] = 1.0
    return TrimAnchoredReference(model, c, nx, d.y0, x_trim, g, h)


class PlantReference:
    """The reference of :class:`ModelReference` with ``model`` "plant": the nonlinear plant
    (:func:`plant_sim.integrator.rk4_step_into`, the same step as the run's) from the
    measured state, at the mean wind of the step, under the fast feedback of each pitch
    layer (interpolated at the set-point's pitch) toward the schedule's trim of a
    set-point moved by :func:`tools.design.reference_model.smoothstep`; its commands
    limited. Not something a firmware runs (the whole plant model each period): the
    bound on what a reference model could give if it were exact."""

    def __init__(self, x, prm, wind, dt, plant_step, gains, x_trim, y_start, target, mr,
                 speed_limit, accel_limit):  # fmt: skip
        self.x = np.asarray(x, float).copy()
        self.prm, self.wind = prm, np.asarray(wind, float).copy()
        self.dt, self.h = dt, plant_step
        self.sub = int(round(dt / plant_step))
        self.gains = sorted(gains, key=lambda g: g[0])  # (pitch, K_ref)
        self.x_trim, self.mr = x_trim, mr
        self.y0, self.y1 = np.asarray(y_start, float), np.asarray(target, float)
        self.v, self.a = speed_limit, accel_limit
        self.u = np.zeros(3)
        self.k = 0
        self.ws, self.x_next = make_workspace(), np.empty(N_STATE)

    def _gain(self, pitch):
        ps = [g[0] for g in self.gains]
        if pitch <= ps[0] or len(ps) == 1:
            return self.gains[0][1]
        if pitch >= ps[-1]:
            return self.gains[-1][1]
        i = int(np.searchsorted(ps, pitch) - 1)
        f = (pitch - ps[i]) / (ps[i + 1] - ps[i])
        return (1 - f) * self.gains[i][1] + f * self.gains[i + 1][1]

    def step(self):
        f = smoothstep(self.k * self.dt, self.mr.ramp_s)
        self.k += 1
        y = self.y0 + f * (self.y1 - self.y0)
        v = -self._gain(y[1]) @ (self.x - self.x_trim(y))
        du = self.a * self.dt
        u = np.clip(np.clip(v, -self.v, self.v), self.u - du, self.u + du)
        x_now = self.x.copy()
        for _ in range(self.sub):
            rk4_step_into(self.x, u, self.wind, self.prm, self.h, self.ws, self.x_next)
            self.x, self.x_next = self.x_next, self.x
        self.u = u
        return x_now, u


def law_step_with_command(ctl: MultivariablePI, x_law, r_law, u_ff, wind_dev: float = 0.0):
    """One period of the controller core (:meth:`MultivariablePI.step`'s law, limits and
    anti-windup unchanged) with the command ``u_ff`` (3,) added to its unconstrained
    command before the limits: the tracking law's u = u_ref + the law's own."""
    dt_ = ctl.dtype
    x = np.asarray(x_law, dtype=dt_).reshape(ctl.n_x)
    r = np.asarray(r_law, dtype=dt_).reshape(ctl.n_y)
    ff, use = ctl.feedforward(wind_dev, r, None)
    ff = (ff if use else np.zeros(ctl.n_u, dt_)) + np.asarray(u_ff, dtype=dt_)
    ctl.u_prev, ctl.integral, alpha = pi_step_into(
        ctl.Kd, ctl.Kp, ctl.Ki, ctl.Ki_pinv, ctl.C, ctl.x0, ctl.u0, ctl._limits_array(), x, r,
        ctl.integral, ctl.u_prev, ff, True, ctl.integrating_outputs, ctl.error,
        ctl.unconstrained, ctl.limited,
    )  # fmt: skip
    ctl.integrating = float(alpha)
    return ctl.u_prev.copy()


def as_designs(design_or_schedule) -> list[Design]:
    """A Design or a sequence of Designs (a schedule), as a list sorted by wind speed."""
    if isinstance(design_or_schedule, Design):
        return [design_or_schedule]
    designs = sorted(design_or_schedule, key=lambda d: d.wind_speed)
    if not designs or not all(isinstance(d, Design) for d in designs):
        raise DesignError("closed loop: expected a Design or a non-empty list of Designs")
    return designs


def make_controller(
    designs: Sequence[Design], dtype=np.float32, aw_gain: float | None = None
) -> tuple[MultivariablePI, GainSchedule]:
    """The firmware's controller core and gain schedule for these designs, built from the
    ``SCH<p>_*`` parameters exactly as the firmware builds them (3 outputs; a two-output
    design has a zero roll column)."""
    params = schedule_params(list(designs))
    sched = GainSchedule(params)
    k, kp, ki, x0 = sched.at(designs[0].wind_speed)
    d0 = designs[0]
    aw = float(BY_NAME["CTL_AW_GAIN"].default) if aw_gain is None else aw_gain
    ctl = MultivariablePI(
        k,
        kp,
        ki,
        OUTPUT_C,
        x0,
        np.zeros(3),
        d0.dt,
        d0.speed_limit,
        d0.accel_limit,
        aw_gain=aw,
        dtype=dtype,
    )
    return ctl, sched


def bumpless(ctl: MultivariablePI, x, setpoint, command=None) -> None:
    """Preload the integral so that the next command equals ``command`` (default zero), as
    the firmware's ``FlightController._bumpless`` does (:meth:`MultivariablePI.
    preload_integral`)."""
    ctl.preload_integral(x, setpoint, np.zeros(ctl.n_u) if command is None else command)


def initial_trim(scenario: StepScenario, vehicle: Vehicle | None = None) -> Trim:
    """The trim the run starts from (raises :class:`plant_sim.errors.TrimError`)."""
    return trim(vehicle or load_vehicle(), scenario.wind_speed, scenario.altitude, scenario.pitch)


def closed_loop_nonlinear(
    design_or_schedule,
    scenario: StepScenario | None = None,
    *,
    vehicle: Vehicle | None = None,
    start: Trim | None = None,
    plant_step: float = DEFAULT_STEP,
    dtype=np.float32,
    filter_wind: bool = True,
    stop_on_divergence: bool = True,
    abort_overshoot: float | None = None,
    prune_settling: float | None = None,
    progress: Callable[[float, float], None] | None = None,
    setpoint_path: SetpointPath | None = None,
    reference_model: ModelReference | None = None,
    **scenario_kw,
) -> dict:
    """Run the nonlinear plant in closed loop with the firmware controller core.

    Parameters
    ----------
    design_or_schedule : Design or sequence of Design
        One design (fixed gains) or a schedule (gains interpolated by the mean wind).
    scenario : StepScenario, optional
        Default: the paper's (8 m/s); keyword arguments (``wind_speed=12.5``, ...) override
        its fields.
    vehicle : Vehicle, optional; default the shipped vehicle
    start : Trim, optional
        The initial trim, if already computed (must match the scenario).
    plant_step : float, s, RK4 step (5 ms; a divisor of the control period)
    dtype : numpy dtype of the controller arithmetic (float32 as on the MCU)
    filter_wind : bool
        Schedule on the firmware's filtered wind (True) or on the raw true wind.
    stop_on_divergence : bool
        Stop when altitude leaves the set-point by :data:`DIVERGED_ALTITUDE` or an angle
        passes :data:`DIVERGED_ANGLE` (the result is then marked ``diverged``).
    abort_overshoot : float, optional
        Stop the run (marked ``aborted``) as soon as either output's overshoot of its
        step exceeds this fraction (a search's shortcut: the candidate is infeasible).
    prune_settling : float, optional
        Stop the run (marked ``pruned``) at the first time t, more than this many seconds
        after the step (and before the disturbance), at which some output is outside its
        2 % band: its settling time is then known to exceed t - t_step (a search's
        shortcut against a candidate that already settles faster).
    progress : callable(t, duration), optional, called every 10 s of simulated time
    setpoint_path : SetpointPath, optional
        Fly the step through the firmware's set-point path (ramps, acceleration limit,
        reference feed-forward); None (default): the set-points step (the paper's test).
    reference_model : ModelReference, optional
        Fly the step through a model-following reference (:func:`model_reference`); not
        with ``setpoint_path``. None (default): the law as before, bit for bit.

    Returns
    -------
    dict
        ``t`` (N,) s; ``y`` (N, 3) absolute altitude m, pitch rad, roll rad; ``setpoint``
        (N, 3); ``u`` (N, 3) winch commands m/s; ``s`` (N, 3) winch line speeds m/s;
        ``tension`` (N, 3) N; ``wind`` (N,) mean wind m/s; ``sched_wind`` (N,);
        ``x`` (N, 18) states; ``diverged`` bool; ``scenario``; ``metrics``
        (:func:`loop_metrics`); with a reference model ``u_ref`` (N, 3), its command
        (NaN before the step), and ``setpoint`` its outputs.
    """
    sc = scenario or StepScenario()
    if scenario_kw:
        sc = replace(sc, **scenario_kw)
    designs = as_designs(design_or_schedule)
    if reference_model is not None and setpoint_path is not None:
        raise DesignError("closed loop: a set-point path and a reference model do not go "
                          "together; give one")  # fmt: skip
    veh = vehicle or load_vehicle()
    tr = start if start is not None else initial_trim(sc, veh)
    dt = designs[0].dt
    sub = int(round(dt / plant_step))
    if sub < 1 or abs(sub * plant_step - dt) > 1e-12:
        raise DesignError(f"plant step {plant_step} s must divide the loop period {dt} s")
    ctl, sched = make_controller(designs, dtype)
    prm = tr.params
    x = np.asarray(tr.state, float).copy()
    wind = np.asarray(tr.wind, float).copy()
    w0 = float(wind[WIND_MEAN])
    # filter_wind False: the schedule follows the true wind unfiltered.
    follower = ScheduleFollower(sched, SCHEDULE_PERIOD, WIND_FILTER_TC if filter_wind else None)
    follower.seed(w0)
    path = setpoint_path
    if len(designs) > 1:
        # the pitch set-point in force at k = 0 (the target when the step is at t = 0; the
        # start, where the path ramps to it)
        stepping = path is None and reference_model is None
        sp0 = sc.targets if sc.t_step <= 0.0 and stepping else sc.initial_outputs
        ctl.set_gains(*follower.gains(sp0[1]))
    if path is not None and path.ref_ff > 0.0:
        ka, kv = sched.reference_gains(follower.wind_f, sc.initial_outputs[1])
        ctl.set_reference_feedforward(path.ref_ff * ka, path.ref_ff * kv)
    sp_path, alt_speed, rates = None, 0.0, None
    # the anemometer feed-forward a design asks for (CTL_WIND_FF; 0: off)
    wind_ff = float(designs[0].extra.get("wind_ff", 0.0))
    layered = len(sched.layers) > 1
    wind_lp = w0
    a_ff = lowpass_coefficient(dt, float(BY_NAME["CTL_WIND_FF_TC"].default))
    y_init = OUTPUT_C @ x
    bumpless(ctl, x, y_init)
    n = int(round(sc.duration / dt))
    t = np.arange(n) * dt
    ys, sps, us = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    ss, tens, winds, sw = np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty(n)
    ref, urefs = None, (np.full((n, 3), np.nan) if reference_model is not None else None)
    w_ref = w0
    xs = np.empty((n, N_STATE))
    ws = make_workspace()
    x_next = np.empty(N_STATE)
    loads, tension, length = np.empty((4, 6)), np.empty(3), np.empty(3)
    target = sc.targets
    every = int(round(SCHEDULE_PERIOD / dt))
    diverged = aborted = pruned = False
    t_prune = sc.t_step + prune_settling if prune_settling is not None else math.inf
    band = 0.02 * np.abs(target - sc.initial_outputs)
    k_end = n
    y_start = sc.initial_outputs
    size = target - y_start
    lim_hi = np.where(size > 0, target + (abort_overshoot or 0.0) * np.abs(size), np.inf)
    lim_lo = np.where(size < 0, target - (abort_overshoot or 0.0) * np.abs(size), -np.inf)
    t_dist = sc.t_disturbance if sc.t_disturbance is not None else math.inf
    for k in range(n):
        tk = t[k]
        wind[WIND_MEAN] = w0 + (
            sc.wind_step if sc.t_disturbance is not None and tk >= sc.t_disturbance - 1e-9 else 0.0
        )
        sp = target if tk >= sc.t_step - 1e-9 else y_init
        if path is not None:  # the firmware's ramps toward it (its schedule at 1 Hz only)
            if sp_path is None:
                sp_path = [float(v) for v in y_init]
            rates, alt_speed = path.step(sp_path, alt_speed, sp, -x[ZD], dt)
            sp = np.array(sp_path)
            if path.ref_ff > 0.0:  # a ramp is the feed-forward's (firmware.controller)
                for i, rate in enumerate(rates):
                    ctl.hold_integral(i, rate != 0.0)
        x_sref = None
        if reference_model is not None and tk >= sc.t_step - 1e-9:
            if ref is None:  # started at the step, at the wind the schedule is on
                w_ref = follower.wind_f
                ref = model_reference(designs, sched, reference_model, w_ref, y_init,
                                      target, (x, prm, wind, plant_step))  # fmt: skip
            x_sref, u_ref = ref.step()
            urefs[k] = u_ref
            sp = OUTPUT_C @ x_sref
            if follower.wind_f != w_ref:
                # the schedule's trim moves with the (filtered) wind, as the law's x0 does
                # without the reference: the wind's share of the state reference kept
                x_sref = x_sref + (np.asarray(sched.at(follower.wind_f, sp[1])[3], float)
                                   - np.asarray(sched.at(w_ref, sp[1])[3], float))  # fmt: skip
        stepped = (path is None and reference_model is None and layered and k > 0
                   and sp[1] != sps[k - 1, 1])  # fmt: skip
        if len(designs) > 1 and (k % every == 0 and k > 0 or stepped):
            # a 2-D schedule takes the gains of a new pitch set-point at once (the firmware
            # ramps its set-point at CTL_ATT_RAMP, which its 1 Hz schedule follows);
            # sp[1]: a 2-D schedule's pitch axis
            if not stepped or k % every == 0:
                gains = follower.update(wind[WIND_MEAN], sp[1])
            else:
                gains = follower.gains(sp[1])
            ctl.set_gains(*gains)
            if path is not None and path.ref_ff > 0.0:
                ka, kv = sched.reference_gains(follower.wind_f, sp[1])
                ctl.set_reference_feedforward(path.ref_ff * ka, path.ref_ff * kv)
            if wind_ff > 0:
                slope = sched.x0_slope(follower.wind_f, sp[1])
                ctl.set_feedforward(wind_feedforward_gain(gains[0], slope, wind_ff))
        if wind_ff > 0:  # the anemometer (noise-free here) low-passed as the firmware does
            wind_lp += a_ff * (wind[WIND_MEAN] - wind_lp)
        if x_sref is not None:  # the law on the deviation from the reference, plus u_ref
            x0_law = ctl.x0.astype(np.float64)
            x_law, r_law = deviation_inputs(x, x_sref, x0_law, OUTPUT_C)
            dev = wind_lp - follower.wind_f if wind_ff > 0 else 0.0
            u = law_step_with_command(ctl, x_law, r_law, u_ref, dev).astype(np.float64)
        elif wind_ff > 0:
            u = ctl.step(x, sp, wind_lp - follower.wind_f, rates).astype(np.float64)
        else:
            u = ctl.step(x, sp, 0.0, rates).astype(np.float64)
        body_loads(x, wind, prm, loads, tension, length)
        h, th, ph = -x[ZD], x[THETA], x[PHI]
        ys[k, 0], ys[k, 1], ys[k, 2] = h, th, ph
        sps[k], us[k], ss[k], tens[k] = sp, u, x[S0 : S0 + 3], tension
        winds[k], sw[k], xs[k] = wind[WIND_MEAN], follower.wind_f, x
        bad = not (math.isfinite(h) and math.isfinite(th) and math.isfinite(ph))
        if bad or (
            stop_on_divergence
            and (
                abs(h - sp[0]) > DIVERGED_ALTITUDE
                or abs(th) > DIVERGED_ANGLE
                or abs(ph) > DIVERGED_ANGLE
            )
        ):
            diverged = True
            k_end = k + 1
            break
        if (
            abort_overshoot is not None
            and sc.t_step <= tk < t_dist
            and (h > lim_hi[0] or h < lim_lo[0] or th > lim_hi[1] or th < lim_lo[1])
        ):
            aborted = True
            k_end = k + 1
            break
        if t_prune < tk < t_dist and (
            abs(h - target[0]) > band[0] or abs(th - target[1]) > band[1]
        ):
            pruned = True
            k_end = k + 1
            break
        for _ in range(sub):
            rk4_step_into(x, u, wind, prm, plant_step, ws, x_next)
            x, x_next = x_next, x
        if progress and k % int(round(10.0 / dt)) == 0:
            progress(tk, sc.duration)
    cut = slice(0, k_end)
    out = {
        "t": t[cut],
        "y": ys[cut],
        "setpoint": sps[cut],
        "u": us[cut],
        "s": ss[cut],
        "tension": tens[cut],
        "wind": winds[cut],
        "sched_wind": sw[cut],
        "x": xs[cut],
        "diverged": diverged,
        "aborted": aborted,
        "pruned": pruned,
        "scenario": sc,
        "speed_limit": designs[0].speed_limit,
        "working_load": float(veh.get("tethers", "working_load")),
    }
    if urefs is not None:
        out["u_ref"] = urefs[cut]
    out["metrics"] = loop_metrics(out, sc)
    return out


def closed_loop_linear(
    design: Design,
    scenario: StepScenario | None = None,
    *,
    start: Trim | None = None,
    vehicle: Vehicle | None = None,
    sample: float = 0.05,
    **scenario_kw,
) -> dict:
    """The same scenario on the linear model of ``design`` (the paper's Figures 7-8 way):
    the continuous loop u = -K dx + Kp e + Ki xi, sampled exactly at ``sample`` (s), no
    limits. The run starts at the *linear* closed loop's equilibrium whose outputs are the
    initial trim's (altitude 150 m, pitch 5 deg): the initial trim itself (x_start - x0) is
    not an equilibrium of the model linearised at the design trim, and starting there would
    add a spurious transient. By linearity the curves are then the initial outputs plus the
    response to the step (10 m, 5 deg), as on the paper's linear model. The wind step
    enters through :func:`tools.design.linearise.wind_input` of the design trim.

    Returns the same keys as :func:`closed_loop_nonlinear` (``y`` absolute; no tension).
    """
    sc = scenario or StepScenario()
    if scenario_kw:
        sc = replace(sc, **scenario_kw)
    veh = vehicle or load_vehicle()
    tr = start if start is not None else initial_trim(sc, veh)
    dtr = trim(veh, design.wind_speed, design.altitude, design.pitch, design.roll)
    bw = wind_input(dtr)
    a, b, c, k = design.A, design.B, design.C, design.K
    kp, ki = design.Kp, design.Ki
    n, m = a.shape[0], c.shape[0]
    a_aug = np.block([[a - b @ k - b @ kp @ c, b @ ki], [-c, np.zeros((m, m))]])
    # inputs: r (m) deviation set-point, w (1) wind deviation
    b_in = np.hstack([np.vstack([b @ kp, np.eye(m)]), np.concatenate([bw, np.zeros(m)])[:, None]])
    big = np.zeros((n + m + m + 1, n + m + m + 1))
    big[: n + m, : n + m] = a_aug
    big[: n + m, n + m :] = b_in
    e = scipy.linalg.expm(big * sample)
    phi, gam = e[: n + m, : n + m], e[: n + m, n + m :]
    y0 = design.y0
    idx = [OUTPUTS3.index(o) for o in design.output_names]
    y_init = (OUTPUT_C @ tr.state)[idx]
    r_before = y_init - y0
    # Start at the linear loop's own equilibrium with the outputs at their initial values
    # (the linear model's image of the initial trim): z_eq = -A_aug^-1 B_r r_before.
    z = -np.linalg.solve(a_aug, b_in[:, :m] @ r_before)
    steps = int(round(sc.duration / sample))
    t = np.arange(steps) * sample
    target = sc.targets[idx]
    ys, us, sps = np.empty((steps, 3)), np.empty((steps, 3)), np.empty((steps, 3))
    for i in range(steps):
        r = (target if t[i] >= sc.t_step - 1e-9 else y_init) - y0
        dw = sc.wind_step if sc.t_disturbance is not None and t[i] >= sc.t_disturbance else 0.0
        dx, xi = z[:n], z[n:]
        ys[i] = OUTPUT_C @ (design.x0 + dx)
        sps[i] = np.nan
        sps[i, idx] = r + y0
        us[i] = -k @ dx + kp @ (r - c @ dx) + ki @ xi
        z = phi @ z + gam @ np.concatenate([r, [dw]])
    out = {
        "t": t,
        "y": ys,
        "setpoint": sps,
        "u": us,
        "s": us,
        "tension": None,
        "wind": sc.wind_speed + np.where(t >= (sc.t_disturbance or math.inf), sc.wind_step, 0.0),
        "diverged": False,
        "scenario": sc,
        "speed_limit": design.speed_limit,
        "working_load": float(veh.get("tethers", "working_load")),
    }
    out["metrics"] = loop_metrics(out, sc)
    return out


def loop_metrics(run: dict, sc: StepScenario) -> dict:
    """Metrics of a run of :func:`closed_loop_nonlinear` (or :func:`closed_loop_linear`).

    Returns
    -------
    dict
        ``altitude`` and ``pitch``: step_metrics (rise_time, settling_time s, overshoot
        fraction, final_error m / rad, plus final_error_deg for pitch); ``recovery``:
        {altitude_s, pitch_s} (inf: not recovered by the end, nan: no disturbance);
        ``tension_min_N``, ``tension_max_N``, ``slack`` (min < ``SLACK_TENSION_N``),
        ``working_load_N``, ``peak_winch_speed_mps`` (line speed), ``peak_command_mps``,
        ``speed_limit_mps``, ``saturated_fraction`` (share of periods with some command
        on its speed limit), ``diverged``, ``aborted``, ``pruned`` (the run was stopped
        early: settling times and recovery are then inf, ``settling_lower_bound_s`` the
        time the run reached after the step), ``end_error_fraction`` per output (largest
        |error| / step over the last 10 % of the step window), ``settling_worst_s``,
        ``overshoot_worst``, and ``disturbance_excursion`` (altitude m, pitch deg).
    """
    t, y = run["t"], run["y"]
    t_end = sc.t_disturbance if sc.t_disturbance is not None else math.inf
    win = (t >= sc.t_step - 1e-9) & (t < t_end - 1e-9)
    stopped = bool(run["diverged"] or run.get("aborted", False) or run.get("pruned", False))
    out: dict = {
        "diverged": bool(run["diverged"]),
        "aborted": bool(run.get("aborted", False)),
        "pruned": bool(run.get("pruned", False)),
        "settling_lower_bound_s": float(t[-1] - sc.t_step) if stopped else None,
    }
    starts = sc.initial_outputs
    tg = sc.targets
    complete = not stopped and t[-1] >= min(t_end, sc.duration) - 1.0
    for j, name in enumerate(("altitude", "pitch")):
        if win.sum() > 2:
            m = step_metrics(t[win] - sc.t_step, y[win, j], tg[j], starts[j])
            tail = win & (t >= t[win][-1] - 0.1 * (t[win][-1] - t[win][0]))
            m["end_error_fraction"] = float(
                np.max(np.abs(y[tail, j] - tg[j])) / abs(tg[j] - starts[j])
            )
        else:
            m = {
                "rise_time": math.inf,
                "settling_time": math.inf,
                "overshoot": math.inf,
                "final_error": math.inf,
                "end_error_fraction": math.inf,
            }
        if not complete:
            m["settling_time"] = math.inf
            m["end_error_fraction"] = math.inf
        if name == "pitch":
            m["final_error_deg"] = math.degrees(m["final_error"])
        out[name] = m
    rec = {"altitude_s": math.nan, "pitch_s": math.nan}
    if sc.t_disturbance is not None and sc.t_disturbance < sc.duration:
        if stopped or t[-1] < sc.duration - 1.0:
            rec = {"altitude_s": math.inf, "pitch_s": math.inf}
        else:
            rec = {
                "altitude_s": recovery_time(
                    t, y[:, 0], sc.t_disturbance, RECOVERY_BAND["altitude"]
                ),
                "pitch_s": recovery_time(t, y[:, 1], sc.t_disturbance, RECOVERY_BAND["pitch"]),
            }
            after = t >= sc.t_disturbance
            out["disturbance_excursion"] = {
                "altitude_m": float(np.max(np.abs(y[after, 0] - y[-1, 0]))),
                "pitch_deg": float(np.degrees(np.max(np.abs(y[after, 1] - y[-1, 1])))),
            }
    out["recovery"] = rec
    if run.get("tension") is not None:
        ten = run["tension"]
        out["tension_min_N"] = float(ten.min())
        out["tension_max_N"] = float(ten.max())
        out["slack"] = bool(ten.min() < SLACK_TENSION_N)
    else:
        out["tension_min_N"] = out["tension_max_N"] = math.nan
        out["slack"] = False
    out["working_load_N"] = run["working_load"]
    out["speed_limit_mps"] = run["speed_limit"]
    out["peak_winch_speed_mps"] = float(np.max(np.abs(run["s"])))
    out["peak_command_mps"] = float(np.max(np.abs(run["u"])))
    if run.get("u_ref") is not None:  # a model-following reference's own command
        out["peak_reference_command_mps"] = float(np.nanmax(np.abs(run["u_ref"])))
    lim = run["speed_limit"]
    out["saturated_fraction"] = float(np.mean(np.any(np.abs(run["u"]) >= lim * (1 - 1e-6), axis=1)))
    out["settling_worst_s"] = max(out["altitude"]["settling_time"], out["pitch"]["settling_time"])
    out["overshoot_worst"] = max(out["altitude"]["overshoot"], out["pitch"]["overshoot"])
    return out


__all__ = [
    "OUTPUT_C",
    "ModelReference",
    "SetpointPath",
    "StepScenario",
    "as_designs",
    "bumpless",
    "closed_loop_linear",
    "closed_loop_nonlinear",
    "initial_trim",
    "loop_metrics",
    "law_step_with_command",
    "make_controller",
    "model_reference",
]
