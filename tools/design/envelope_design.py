"""Whole-envelope designs beside the paper's: integral-augmented discrete LQR (LQI) with a
prescribed degree of stability, a tension term in the cost, and a reference feed-forward,
all in the firmware's own law (python-control style: flat functions, numpy docstrings).

The firmware runs, unchanged (:class:`firmware.controller.MultivariablePI`)::

    u_k = u0 - Kd (x_k - x0) + Kp e_k + Ki xi_k,   xi_{k+1} = xi_k + dt e_k,   e = r - C x

The paper's design (:func:`tools.design.control_design.design`, ``--design paper``) finds Kd by
LQR and then Ki and Kp by Davison / Penttinen-Koivo, which leans on a separation of time
scales (the integral loops slower than every LQR pole). Where that fails (the roll loop at
4-6 m/s, the pitch loop at 17.5-25 m/s and 5 deg: decays of 0.001-0.005 /s, see
``issues stops``) it cannot be tuned out. Here the three (altitude, pitch, roll) integrals
are states of the design model and one Riccati equation gives the state and integral gains
together (the LQ servo of Young and Willems, 1972; MATLAB's ``lqi`` with the same forward
Euler integrator):

* **Augmented discrete model** (the firmware's loop exactly)::

      [dx; xi]_{k+1} = [[Ad, 0], [-dt C, I]] [dx; xi]_k + [[Bd], [0]] u_k     (r = 0)

  and ``u = -[Kx, Kxi] [dx; xi]`` from ``dlqr``; the firmware's Ki is ``-Kxi``.
* **Prescribed degree of stability** (Anderson and Moore, *Optimal control: linear
  quadratic methods*, sec. 3.5): the Riccati equation is solved for the model scaled by
  ``rho = exp(alpha dt)``; every closed-loop eigenvalue then lies inside the circle of
  radius ``1 / rho`` (:func:`lqi_gain`), i.e. every mode of the firmware's loop, integrals
  included, decays at ``alpha`` /s or faster. Default :data:`ALPHA` 0.03 /s against the
  issue's 0.02 /s.
* **Tension term** (the Altaeros patents' "tether tension regulation" in the trade-off,
  US 11,230,391): the linearised tether tensions ``dT = C_T dx`` (:func:`tension_matrix`)
  enter the cost as ``dT' W_T dT`` with ``W_T = 1 / T_dev^2``, ``T_dev`` a fraction
  (:data:`TENSION_DEV`) of the smallest trim tension: the LQR then keeps the least loaded
  line's swings, and its slack, small in gusts.
* **Reference feed-forward** (two-degree-of-freedom servo): with ``Kx`` the total state
  gain, any Kp can be chosen and ``Kd = Kx - Kp C`` keeps ``Kd + Kp C``, hence every
  closed-loop eigenvalue, unchanged (:func:`feedforward_split`): Kp only places the
  response to the set-point. ``Kp = ff (Kx Nx + Nu)`` with ``[A B; C 0][Nx; Nu] = [0; I]``
  (:func:`steady_state_map`) moves the state straight to the new equilibrium; ``ff`` = 1
  leaves the integral at rest in steady state (it then only corrects model error), 0 is a
  pure LQI.

Roll is an output at every point (the decay is guaranteed by construction, not tuned).

Split designs (``lqi-split``, ``lqi-split-ff``)
-----------------------------------------------
Flown in the rig (estimator, sensor noise, turbulence), the LQI above slackens its lines
18-66 % of the time, even in still air at 4 m/s: its yaw-rate gain is 1300 m/s per rad/s
there (the prescribed decay forces the weak weathervane mode), so the IMU's 0.05 deg/s rate
noise alone is a 1.3 m/s winch command; and its gains are made at 10 deg pitch, where the
turbulence flights hold 5 deg (at 5 deg its 10-deg gains leave a lateral mode growing at
0.03-0.09 /s). The split designs answer both, after the field:

* **Separate loops on the tether-rate combinations** (Altaeros Energies, US 9,187,165 and
  US 11,230,391, Vermillion, Glass and Goessling: altitude by the average tether release
  rate, pitch by the fore-aft difference, roll by the left-right difference, the controller
  trading transient response, pointing accuracy and tether tension regulation). Here
  :func:`mode_transform` splits the model exactly (a symmetric vehicle at zero roll) into a
  longitudinal LQ servo (altitude, pitch; fore and aft-mean rates) and a lateral one (roll;
  the aft difference), each with its own prescribed decay (:data:`LATERAL_ALPHA` for the
  lateral loop) and input weight.
* **A sensor-noise budget** (the LQG trade-off of the control weight against measurement
  noise, MATLAB ``lqg``/``lqgtrack``; here made on the firmware's fixed estimator): each
  loop's input weight is raised until the winch-command noise the sensors make through the
  gains is at most :data:`NOISE_BUDGET` (:func:`command_noise`).
* **A schedule over wind and pitch set-point** (gain scheduling on the slowly varying
  operating condition, interpolated between designs: Leith and Leithead, "Survey of
  gain-scheduling analysis and design", Int. J. Control 73 (11), 2000; Rugh and Shamma,
  Automatica 36, 2000): layers at :data:`SPLIT_PITCHES`, bilinear in the firmware
  (:class:`firmware.gain_schedule.GainSchedule`), transfer bumpless by the integral's
  rescaling in :meth:`firmware.controller.MultivariablePI.set_gains`. :func:`schedule_decays`
  checks the decay half-way between layers too.
* ``lqi-split-ff`` adds the **anemometer as a measured disturbance** (feed-forward of the
  trim's wind derivative, :func:`firmware.controller.wind_feedforward_gain`: the static gain
  that cancels the steady-state effect of a wind change) and the tension term
  (:data:`SPLIT_TENSION_DEV`).
"""

from __future__ import annotations

import math

import control
import numpy as np

from plant_sim.dynamics import body_loads
from plant_sim.trim import Trim
from tools.design.control_design import (
    DEFAULT_DT,
    Design,
    DesignError,
    _sorted_eig,
    augmented_continuous,
    augmented_discrete,
    bryson_weights,
    check_stabilisable,
    dc_gain,
    discretise,
    input_allocation,
    markov_parameter,
)
from tools.design.linearise import LinearModel, default_steps, linearise

#: The design names ``--design`` accepts.
DESIGNS = ("paper", "lqi", "lqi-tension", "lqi-split", "lqi-split-ff", "lqi-split-mm")
#: Prescribed degree of stability, 1/s: every closed-loop eigenvalue of the discrete loop
#: has |z| <= exp(-ALPHA dt). 0.03 /s leaves a margin over the issue's 0.02 /s for the
#: interpolation between points.
ALPHA = 0.03
#: Largest acceptable integral per output (Bryson), output unit x s: the largest error
#: tolerated (0.5 m, 1 deg, 1 deg) over the time it may last (20 s, 10 s, 20 s).
INTEGRAL_MAX = {"altitude": 0.5 * 20.0, "pitch": math.radians(1.0) * 10.0,
                "roll": math.radians(1.0) * 20.0}  # fmt: skip
#: Largest acceptable tension swing as a fraction of the smallest trim tension (the
#: ``lqi-tension`` design): 0.3 leaves 70 % of the least loaded line's tension in reserve.
TENSION_DEV = 0.3
#: Reference feed-forward fraction (Kp = ff (Kx Nx + Nu)).
FEEDFORWARD = 1.0
OUTPUTS3 = ("altitude", "pitch", "roll")


def tension_matrix(trim: Trim, eps_x=None) -> np.ndarray:
    """C_T (3, 18): the tether tensions' derivative with respect to the state at the trim,
    by central differences of :func:`plant_sim.dynamics.body_loads` (N per state unit).

    Parameters
    ----------
    trim : plant_sim.trim.Trim
    eps_x : (18,) array_like, optional; default :func:`tools.design.linearise.default_steps`
    """
    steps = default_steps() if eps_x is None else np.asarray(eps_x, float)
    x0 = np.asarray(trim.state, float)
    wind = np.asarray(trim.wind, float)
    loads, tension, length = np.empty((4, 6)), np.empty(3), np.empty(3)
    out = np.empty((3, x0.size))
    for j in range(x0.size):
        xp, xm = x0.copy(), x0.copy()
        xp[j] += steps[j]
        xm[j] -= steps[j]
        body_loads(xp, wind, trim.params, loads, tension, length)
        tp = tension.copy()
        body_loads(xm, wind, trim.params, loads, tension, length)
        out[:, j] = (tp - tension) / (2.0 * steps[j])
    return out


def lqi_gain(ad, bd, c, q, r, qi, dt: float, alpha: float = ALPHA):
    """Discrete LQ servo gain with a prescribed degree of stability.

    Parameters
    ----------
    ad, bd : (n, n), (n, k) array_like, the ZOH plant at period dt
    c : (m, n) array_like, the controlled outputs
    q : (n, n) array_like, state weight; r : (k, k) input weight
    qi : (m, m) array_like, weight of the integrals xi (xi_{k+1} = xi_k + dt (r - C x))
    dt : float, s
    alpha : float, 1/s, >= 0: every eigenvalue of the closed loop has |z| <= exp(-alpha dt)

    Returns
    -------
    Kx : (k, n) ndarray, state gain (u = -Kx dx - Kxi xi)
    Kxi : (k, m) ndarray, integral gain
    E : ndarray, closed-loop eigenvalues (discrete) of the augmented loop

    Examples
    --------
    A scalar integrator x+ = x + dt u, y = x: the closed loop decays at alpha or faster.

    >>> kx, kxi, e = lqi_gain([[1.0]], [[0.01]], [[1.0]], [[1.0]], [[1.0]], [[1.0]], 0.01, 0.5)
    >>> bool(np.max(np.abs(e)) <= np.exp(-0.5 * 0.01))
    True
    """
    ad, bd, c = (np.atleast_2d(np.asarray(v, float)) for v in (ad, bd, c))
    n, k = bd.shape
    m = c.shape[0]
    if not alpha >= 0:
        raise DesignError(f"alpha: expected a decay rate >= 0 in 1/s, got {alpha}")
    phi = np.block([[ad, np.zeros((n, m))], [-dt * c, np.eye(m)]])
    gam = np.vstack([bd, np.zeros((m, k))])
    qa = np.block(
        [[np.asarray(q, float), np.zeros((n, m))], [np.zeros((m, n)), np.asarray(qi, float)]]
    )
    rho = math.exp(alpha * dt)
    if m == 0:  # no integral (a loop left without one): the LQR at the prescribed decay
        phi, gam, qa = ad, bd, np.asarray(q, float)
    try:
        kk, _, _ = control.dlqr(rho * phi, rho * gam, qa, np.asarray(r, float))
    except Exception as exc:  # noqa: BLE001 - slycot / scipy raise several kinds
        raise DesignError(
            f"no LQ servo with a decay of {alpha:g} /s: the augmented plant is not "
            f"stabilisable at that rate ({exc})"
        ) from None
    kk = np.asarray(kk)
    e = np.linalg.eigvals(phi - gam @ kk)
    return kk[:, :n], kk[:, n:], e


def steady_state_map(a, b, c) -> tuple[np.ndarray, np.ndarray]:
    """(Nx, Nu) with A Nx + B Nu = 0, C Nx = I: the equilibrium state and input per unit
    output change (continuous model; the least-norm solution when there are more inputs
    than outputs).

    Examples
    --------
    >>> nx, nu = steady_state_map([[-1.0]], [[2.0]], [[1.0]])
    >>> float(nx[0, 0]), float(nu[0, 0])
    (1.0, 0.5)
    """
    a, b, c = (np.atleast_2d(np.asarray(v, float)) for v in (a, b, c))
    n, k = b.shape
    m = c.shape[0]
    big = np.block([[a, b], [c, np.zeros((m, k))]])
    rhs = np.vstack([np.zeros((n, m)), np.eye(m)])
    sol, *_ = np.linalg.lstsq(big, rhs, rcond=None)
    if np.linalg.norm(big @ sol - rhs) > 1e-6 * max(1.0, np.linalg.norm(sol)):
        raise DesignError("the outputs have no equilibrium for every set-point (a zero at s = 0)")
    return sol[:n], sol[n:]


def feedforward_split(kx, c, kp) -> np.ndarray:
    """Kd = Kx - Kp C: the firmware's state gain that, with its Kp e term, makes the total
    state feedback Kx (the closed-loop eigenvalues do not depend on Kp)."""
    return np.asarray(kx, float) - np.asarray(kp, float) @ np.asarray(c, float)


def lqi_design(
    trim: Trim,
    outputs=OUTPUTS3,
    *,
    alpha: float = ALPHA,
    tension_dev: float | None = None,
    feedforward: float = FEEDFORWARD,
    maxima: dict | None = None,
    integral_max: dict | None = None,
    dt: float = DEFAULT_DT,
    lin: LinearModel | None = None,
) -> Design:
    """The LQ servo design at one trim, as a :class:`tools.design.control_design.Design` (so the
    schedule, the parameter file and the design checks take it as they take the paper's).

    Parameters
    ----------
    trim : plant_sim.trim.Trim
    outputs : sequence of str, among altitude, pitch, roll (default all three)
    alpha : float, 1/s, prescribed degree of stability (:data:`ALPHA`)
    tension_dev : float, optional; fraction of the smallest trim tension tolerated as a
        swing (:data:`TENSION_DEV`); None leaves tension out of the cost
    feedforward : float, reference feed-forward fraction ff (Kp = ff (Kx Nx + Nu))
    maxima : dict, optional; Bryson overrides (:func:`tools.design.control_design.bryson_weights`)
    integral_max : dict, optional; overrides of :data:`INTEGRAL_MAX`
    dt : float, s, loop period
    lin : LinearModel, optional; a linearisation of ``trim`` to reuse

    Returns
    -------
    Design ; ``extra`` holds ``design`` ("lqi"), alpha, the tension weight and Nx, Nu.
    """
    lin = linearise(trim) if lin is None else lin
    outputs = tuple(outputs)
    try:
        rows = lin.output_rows(outputs)
    except KeyError as exc:
        raise DesignError(str(exc.args[0])) from None
    if not outputs:
        raise DesignError("at least one output is needed")
    q, r = bryson_weights(lin, maxima)
    c_t = None
    if tension_dev is not None:
        if not tension_dev > 0:
            raise DesignError(f"tension_dev: expected a positive fraction, got {tension_dev}")
        t_dev = tension_dev * float(np.min(trim.tension))
        c_t = tension_matrix(trim)
        q = q + c_t.T @ c_t / t_dev**2
    imax = dict(INTEGRAL_MAX, **(integral_max or {}))
    qi = np.diag([1.0 / imax[o] ** 2 for o in outputs])
    a, b = lin.A, lin.B
    c = lin.C[rows]
    check_stabilisable(a, b)
    ad, bd = discretise(lin, dt)
    kx, kxi, _ = lqi_gain(ad, bd, c, q, r, qi, dt, alpha)
    ki = -kxi
    nx, nu = steady_state_map(a, b, c)
    kp = feedforward * (kx @ nx + nu)
    kd = feedforward_split(kx, c, kp)
    d = _design_from_gains(trim, lin, a, b, c, ad, bd, kx, kd, kp, ki, q, r, outputs, dt,
                           feedforward)  # fmt: skip
    d.extra.update(
        design="lqi-tension" if c_t is not None else "lqi",
        alpha=float(alpha),
        tension_dev=tension_dev,
        feedforward=float(feedforward),
        Nx=nx,
        Nu=nu,
        Kx=kx,
        Qi=qi,
    )
    return d


def discrete_decay(d: Design) -> float:
    """The slowest decay (1/s) of the firmware's discrete loop: -ln max|z| / dt."""
    return -float(np.log(np.max(np.abs(d.eig_closed_discrete)))) / d.dt


__all__ = [
    "ALPHA",
    "DESIGNS",
    "command_noise",
    "mode_transform",
    "schedule_decays",
    "split_lqi_design",
    "discrete_decay",
    "roll_integral_check",
    "roll_static_zero",
    "feedforward_split",
    "lqi_design",
    "lqi_gain",
    "steady_state_map",
    "tension_matrix",
    "flight_settings",
    "load_split_tuning",
    "split_tuning",
]


def build_envelope_schedule(
    vehicle,
    winds=None,
    design: str = "lqi",
    altitude: float = 150.0,
    pitch: float = math.radians(10.0),
    outputs=OUTPUTS3,
    dt: float = DEFAULT_DT,
    progress=None,
    **kw,
) -> list[Design]:
    """One design per wind speed: ``design`` "paper" is
    :func:`tools.design.schedule_builder.build_schedule` unchanged; "lqi" and "lqi-tension" are
    :func:`lqi_design` (the latter with :data:`TENSION_DEV`), with :func:`point_tuning`'s
    numbers unless given in ``kw``.

    Raises
    ------
    DesignError
        An unknown design name, or a wind outside the envelope of the schedule.
    """
    from plant_sim.trim import trim
    from tools.design.schedule_builder import DEFAULT_WINDS, build_schedule

    winds = DEFAULT_WINDS if winds is None else tuple(winds)
    if design not in DESIGNS:
        raise DesignError(f"unknown design {design!r}; expected one of {', '.join(DESIGNS)}")
    if design == "paper":
        return build_schedule(vehicle, winds, altitude, pitch, outputs=outputs, dt=dt,
                              progress=progress)  # fmt: skip
    if design.startswith("lqi-split"):
        return _split_schedule(vehicle, winds, design, altitude, dt, progress, **kw)
    out = []
    for i, w in enumerate(winds):
        tr = trim(vehicle, float(w), altitude, pitch)
        args = dict(point_tuning(float(w)))
        if design == "lqi-tension":
            args["tension_dev"] = TENSION_DEV
        args.update(kw)
        out.append(lqi_design(tr, outputs=outputs, dt=dt, **args))
        if progress:
            progress(i + 1, len(winds), w)
    return out


#: m/s^2: the altitude set-point's acceleration limit the split designs are flown with
#: (CTL_ALT_ACC, ``firmware/setpoint_shaping.py``). The hil rehearsals (``lta sim``, seed
#: 7, sensor noise on, bat35) with 0 / 0.02 / 0.03 / 0.05: at 15 m/s the 2 deg pitch step
#: overshoots 76 / 8.1 / 8.2 / 14.3 % and the 10 m climb settles in 28.1 / 41.4 / 35.6 /
#: 32.0 s; at 8 m/s 0.03 takes the 5 deg step's overshoot from 5.2 to 2.0 % and the climb's
#: settling from 28.6 to 37.2 s (the target is 40 s).
SPLIT_ALT_ACC = 0.03


def flight_settings(d: Design, alt_accel: float = SPLIT_ALT_ACC) -> dict[str, float]:
    """The firmware parameters a design is flown with beside its gains: the anemometer
    feed-forward it was made for (``lqi-split-ff``, CTL_WIND_FF), and for the split designs
    (whose Kp already holds the step's reference, Kx Nx + Nu) the ramp's rate fed forward
    on top (CTL_REF_FF: the rehearsals' 10 m climbs settle in 28-29 s instead of 50-51 s,
    ``tools/experiments/results/hil/``) and the climb eased in and out (CTL_ALT_ACC
    ``alt_accel``, m/s^2, default :data:`SPLIT_ALT_ACC`; a vehicle's own is
    ``lta design --alt-acc``)."""
    out = {}
    if d.extra.get("wind_ff"):
        out["CTL_WIND_FF"] = float(d.extra["wind_ff"])
    if str(d.extra.get("design", "")).startswith("lqi-split"):
        out["CTL_REF_FF"] = 1.0
        out["CTL_ALT_ACC"] = float(alt_accel)
    return out


#: The anemometer feed-forward fraction of ``lqi-split-ff`` (CTL_WIND_FF).
WIND_FF = 1.0
#: The pitch set-points (deg) of the split designs' layers: the schedule is over wind and
#: pitch (bilinear, :class:`firmware.gain_schedule.GainSchedule`). One layer at 10 deg
#: alone is not enough: a split design made at 10 deg loses its lateral loop at 5 deg
#: (growing at 0.065 /s at 4 m/s, 0.03-0.09 /s across the winds on bat35), and the
#: turbulence flights and the step test start at 5 deg.
SPLIT_PITCHES = (5.0, 7.5, 10.0)
#: The tension term of ``lqi-split-ff`` (fraction of the smallest trim tension tolerated as
#: a swing): 0.5 took a 2-min scale-1 flight at 17.5 m/s (seed 1) from 4.6 to 2.9 % slack.
#: Tighter (lqi-tension's 0.3) puts 100 m/s per m on z at 4 m/s: the noise budget then
#: has to cut the whole loop back.
SPLIT_TENSION_DEV = 0.5


#: 1/s: a roll integral is kept at a wind only if the zero of the roll response to the
#: left-right input (:func:`roll_static_zero`) stays at least this far from the origin at
#: every pitch the layers span (checked every :data:`ROLL_ZERO_STEP_DEG`), without a change
#: of sign. A zero at the origin cancels the integrator (no gain makes it decay); a zero
#: nearer than the issue's 0.02 /s decay holds the integral's pole near it. On bat35 the
#: zero crosses the origin at 9.2 deg (4 m/s), 7.2 deg (6 m/s) and 5.4 deg (8 m/s), and
#: is 0.012-0.018 /s at 10 m/s and 5-6 deg: there the half-way decays with a roll integral
#: were 0.003, 0.006 and -0.004 /s whatever the gains (a joint search over the three
#: layers' lateral gains, within the noise budget, found no better than 0.003 /s).
ROLL_ZERO_MIN = 0.02
#: deg: the pitch step of that check.
ROLL_ZERO_STEP_DEG = 0.5


def roll_static_zero(lin: LinearModel) -> float:
    """The real part (1/s) of the transmission zero nearest the origin from the aft
    left-right input to roll, in the lateral motion alone (:func:`mode_transform`): where it
    crosses zero the steady roll per unit left-right input changes sign (a roll reversal:
    the sideslip's roll moment outweighs the tethers' at that wind and pitch).

    The zeros are the finite generalised eigenvalues of ([A B; C 0], [I 0; 0 0]).
    """
    import scipy.linalg

    t, tu, _, anti = mode_transform(lin.state_names)
    a = (t @ lin.A @ t.T)[np.ix_(anti, anti)]
    b = (t @ lin.B @ tu.T)[np.ix_(anti, [2])]
    c = (lin.C[lin.output_rows(("roll",))] @ t.T)[:, anti]
    n = a.shape[0]
    m = np.block([[a, b], [c, np.zeros((1, 1))]])
    e = scipy.linalg.block_diag(np.eye(n), np.zeros((1, 1)))
    z = scipy.linalg.eigvals(m, e)
    z = z[np.isfinite(z)]
    return float(z[np.argmin(np.abs(z))].real)


def roll_integral_check(vehicle, wind: float, altitude: float, pitches) -> dict:
    """Whether a roll integral can decay at this wind over the pitch range of ``pitches``
    (deg): {"keep": bool, "zero_min_per_s": smallest |zero|, "at_pitch_deg": where,
    "reversal_deg": pitch of a sign change (or None)} (see :data:`ROLL_ZERO_MIN`)."""
    from plant_sim.trim import trim

    lo, hi = min(pitches), max(pitches)
    grid = np.arange(lo, hi + 1e-9, ROLL_ZERO_STEP_DEG)
    zs = [roll_static_zero(linearise(trim(vehicle, float(wind), altitude, math.radians(p))))
          for p in grid]  # fmt: skip
    i = int(np.argmin(np.abs(zs)))
    rev = None
    for j in range(len(zs) - 1):
        if np.sign(zs[j]) != np.sign(zs[j + 1]):  # linear between the grid's pitches
            rev = float(grid[j] + (grid[j + 1] - grid[j]) * zs[j] / (zs[j] - zs[j + 1]))
            break
    return {"keep": bool(rev is None and abs(zs[i]) >= ROLL_ZERO_MIN),
            "zero_min_per_s": float(abs(zs[i])), "at_pitch_deg": float(grid[i]),
            "reversal_deg": rev}  # fmt: skip


#: 1/s: the slowest decay tolerated half-way between a wind without the roll integral and
#: the next one with it (the issue's 0.02 /s). Half-way the firmware holds half the roll
#: integral: on bat35 it decays at 0.014 /s at 11.25 m/s and 0.0198 /s at 13.75 m/s, so
#: this rule alone would bring it in at 17.5 m/s (0.024 /s at 16.25 m/s), where
#: ``ROLL_OUT_FROM`` leaves it out all the same.
ROLL_BLEND_MIN_DECAY = 0.02


def interpolated_decay(
    sched, vehicle, wind: float, pitch_deg: float, altitude: float, dt: float
) -> float:
    """The slowest decay (1/s) of the gains the firmware interpolates from ``sched``
    (:class:`firmware.gain_schedule.GainSchedule`) at (wind, pitch), on the plant linearised
    there. An output whose integral acts nowhere (roll left out: a zero column) is not in
    the loop, as in the firmware: its integrator is no closed-loop mode."""
    from plant_sim.trim import trim
    from tools.design.control_design import augmented_discrete

    lin = linearise(trim(vehicle, wind, altitude, math.radians(pitch_deg)))
    k, kp, ki, c = interpolated_law(sched, wind, pitch_deg, lin)
    ad, bd = discretise(lin, dt)
    phi, _ = augmented_discrete(ad, bd, c, k, kp, ki, dt)
    return -float(np.log(np.max(np.abs(np.linalg.eigvals(phi))))) / dt


def interpolated_law(sched, wind: float, pitch_deg: float, lin: LinearModel):
    """(K, Kp, Ki, C): the gains the firmware interpolates from ``sched`` at (wind, pitch),
    with the columns of the outputs whose integral acts somewhere (roll left out: a zero
    column is no loop in the firmware), and ``lin``'s output rows for them."""
    k, kp, ki, _ = sched.at(wind, math.radians(pitch_deg))
    used = [j for j in range(len(OUTPUTS3)) if np.any(ki[:, j] != 0.0)]
    c = lin.C[lin.output_rows(tuple(OUTPUTS3[j] for j in used))]
    return k, kp[:, used], ki[:, used], c


def _blend_decay(vehicle, designs, wind: float, altitude: float, dt: float) -> float:
    """The slowest decay (1/s) at ``wind`` over the layers' pitches and the half-way
    pitches, of the gains the firmware interpolates there from ``designs``."""
    from firmware.gain_schedule import GainSchedule
    from tools.design.schedule_builder import schedule_params

    sched = GainSchedule(schedule_params(list(designs)))
    halves = zip(SPLIT_PITCHES[:-1], SPLIT_PITCHES[1:], strict=True)
    pitches = list(SPLIT_PITCHES) + [0.5 * (a + b) for a, b in halves]
    return min(interpolated_decay(sched, vehicle, wind, pd, altitude, dt) for pd in pitches)


def _split_schedule(vehicle, winds, design, altitude, dt, progress, **kw) -> list[Design]:
    """The split design at every (wind, pitch) of ``winds`` x :data:`SPLIT_PITCHES`; the
    roll integral left out of every layer at a wind where :func:`roll_integral_check` finds
    the roll response reversing or its zero too near the origin (the same at every layer,
    so the firmware's blend between layers never halves a roll integral), where blending
    it in from the wind below would not decay, and from ``kw["roll_out_from"]`` (default
    :data:`tools.design.schedule_builder.ROLL_OUT_FROM`, 17.5 m/s) on."""
    import logging

    from plant_sim.trim import trim
    from tools.design.schedule_builder import ROLL_OUT_FROM

    log = logging.getLogger("schedule")
    roll_out_from = float(kw.pop("roll_out_from", ROLL_OUT_FROM))
    table = kw.pop("split_table", None)  # a vehicle's own SPLIT_TUNING (None: bat35's)
    if design == "lqi-split-mm":  # the same sampled vehicles at every point
        from tools.design.multi_model import sample_vehicles

        kw.setdefault("lateral_vehicles", sample_vehicles(vehicle))
    grid, warm = {}, {}
    winds = [float(w) for w in winds]
    for iw, w in enumerate(winds):
        args = dict(point_tuning(float(w)))
        args.update(split_tuning(float(w), table))
        if design == "lqi-split-ff":
            args["wind_ff"] = WIND_FF
            args["tension_dev"] = SPLIT_TENSION_DEV
        args.update(kw)
        kept = None
        roll = roll_integral_check(vehicle, w, altitude, SPLIT_PITCHES)
        if "lateral_vehicles" in args:
            # lqi-split-mm: the lateral loop made robust is a state feedback at every wind.
            # With the roll integral kept where the check allows (12.5 m/s), the nominal's
            # loop decayed at 0.003 /s at 12.75 m/s and 0.011 /s at 17.1 m/s, between
            # points with and without it (the first form, results/campaign/README.md).
            roll = dict(roll, keep=False, multi_model=True)
        elif w >= roll_out_from:
            # As the paper's schedule (ROLL_OUT_FROM's drive-stall losses), and flown: with
            # the roll integral at 17.5-25 m/s, scale-1 Dryden, seeds 1-2, 10 min, the
            # shroud rolled to 21 / 35 deg (17.5 / 25 m/s, seed 1) and rolled over (25 m/s,
            # seed 2); without it 14 / 18 deg and no roll-over.
            roll = dict(roll, keep=False, wind_from_mps=roll_out_from)
        elif roll["keep"] and iw > 0 and not grid[(SPLIT_PITCHES[0], winds[iw - 1])].extra[
                "roll_check"]["keep"]:  # fmt: skip
            # The firmware blends the roll integral in from the wind below, where it is out:
            # half-way, half the integral against a zero still near the origin. Keep it
            # here only if that blend decays (else it comes in one wind later).
            trial = {pd: split_lqi_design(trim(vehicle, w, altitude, math.radians(pd)), dt=dt,
                                          lateral_warm=warm.get(pd), **args)
                     for pd in SPLIT_PITCHES}  # fmt: skip
            lower = [grid[(pd, winds[iw - 1])] for pd in SPLIT_PITCHES]
            mid = 0.5 * (winds[iw - 1] + w)
            dec = _blend_decay(vehicle, lower + list(trial.values()), mid, altitude, dt)
            if dec < ROLL_BLEND_MIN_DECAY:
                roll = dict(roll, keep=False, blend_decay_per_s=dec, blend_wind_mps=mid)
            else:
                kept = trial  # the layers as they will be flown: not designed twice
        if not roll["keep"]:
            args["roll_integral"] = False
            if roll.get("multi_model"):
                where = "the multi-model lateral loop is a state feedback at every wind"
            elif "wind_from_mps" in roll:
                where = f"left out from {roll['wind_from_mps']:g} m/s on, as the paper's schedule"
            elif "blend_decay_per_s" in roll:
                where = (
                    f"the roll integral blended in from {winds[iw - 1]:g} m/s decays at "
                    f"{roll['blend_decay_per_s']:.4f} /s at {roll['blend_wind_mps']:g} m/s"
                )
            elif roll["reversal_deg"] is not None:
                where = (
                    f"the roll response to the left-right input reverses at "
                    f"{roll['reversal_deg']:.1f} deg"
                )
            else:
                where = (
                    f"the roll response's zero is at {roll['zero_min_per_s']:.4f} /s at "
                    f"{roll['at_pitch_deg']:g} deg"
                )
            log.warning("%g m/s: roll integral left out of the split design (%s); roll "
                        "held level by state feedback",
                        w, where)  # fmt: skip
        first = {}
        for pd in SPLIT_PITCHES:
            if kept is not None:
                d = kept[pd]
            else:
                tr = trim(vehicle, float(w), altitude, math.radians(pd))
                d = split_lqi_design(tr, dt=dt, lin=linearise(tr), lateral_warm=warm.get(pd),
                                     **args)  # fmt: skip
            d.extra["roll_check"] = roll
            if not roll["keep"]:
                d.extra["roll_left_out"] = dict(roll)
            first[pd] = d
        # Each layer keeps its own budget scales. Giving every layer of a wind the largest
        # (r_scales) was tried: half-way decays at 4-8 m/s fell further (to -0.02 /s), as
        # the lateral mode's open-loop decay moves from 0.018 /s at 5 deg to 0.003 /s at
        # 7.5 deg (6 m/s) and the weak lateral authority is tuned to each pitch.
        for pd, d in first.items():
            grid[(pd, w)] = d
            warm[pd] = d.extra.get("lateral_row")  # lqi-split-mm: the next wind starts here
        if progress:
            progress(len(grid), len(winds) * len(SPLIT_PITCHES), w)
    return [grid[(pd, w)] for pd in SPLIT_PITCHES for w in winds]


def split_tuning(wind: float, table: dict | None = None) -> dict:
    """The split design's numbers at one wind (m/s), over :func:`point_tuning`'s: the
    longitudinal alpha and the integral weights of ``table`` (default
    :data:`SPLIT_TUNING`, bat35's; another vehicle's from :func:`load_split_tuning`)."""
    return point_tuning(wind, SPLIT_TUNING if table is None else table)


#: The keys of a split tuning file's ``[[point]]`` (after ``wind``), in the table's order.
SPLIT_TUNING_KEYS = ("alpha", "altitude_integral", "pitch_integral")


def load_split_tuning(path) -> dict[float, tuple[float, float, float]]:
    """A vehicle's own :data:`SPLIT_TUNING` from a TOML file, one ``[[point]]`` per wind::

        [[point]]
        wind = 17.5               # m/s
        alpha = 0.117             # 1/s, the longitudinal prescribed decay
        altitude_integral = 0.35  # scale of the altitude integral limit (larger: weaker)
        pitch_integral = 0.4      # the same for pitch

    Raises
    ------
    DesignError
        The file unreadable, or a point without one of these numbers, one not > 0, or a
        wind given twice (the message names the file, the point and what was expected).
    """
    import tomllib
    from pathlib import Path

    try:
        data = tomllib.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise DesignError(f"{path}: not a readable TOML split tuning file ({exc})") from None
    points = data.get("point")
    if not isinstance(points, list) or not points:
        raise DesignError(
            f"{path}: expected [[point]] tables (wind, {', '.join(SPLIT_TUNING_KEYS)})"
        )
    table = {}
    for i, pt in enumerate(points, 1):
        row = []
        for key in ("wind", *SPLIT_TUNING_KEYS):
            v = pt.get(key) if isinstance(pt, dict) else None
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    math.isfinite(v) and v > 0):  # fmt: skip
                raise DesignError(f"{path}: point {i}: {key} = {v!r}, expected a number > 0")
            row.append(float(v))
        if row[0] in table:
            raise DesignError(f"{path}: point {i}: wind {row[0]:g} m/s given twice")
        table[row[0]] = tuple(row[1:])
    return dict(sorted(table.items()))


def point_tuning(wind: float, table: dict | None = None) -> dict:
    """The LQ servo's numbers at one wind speed (m/s): the degree of stability and the
    integral weights (``table``, default :data:`TUNING`; linear in wind between its rows)."""
    table = TUNING if table is None else table
    ws = np.array(sorted(table))
    col = [np.interp(wind, ws, [table[w][j] for w in ws]) for j in range(3)]
    scale = {"altitude": col[1], "pitch": col[2], "roll": 1.0}
    return {"alpha": float(col[0]),
            "integral_max": {k: float(v * scale[k]) for k, v in INTEGRAL_MAX.items()}}  # fmt: skip


#: (alpha 1/s, altitude and pitch integral scales) by wind speed (m/s): a faster
#: prescribed decay and stronger integrals at high wind, where the trim moves most between
#: 5 and 10 deg (the tensions by up to x1.9) and the step test's altitude overshoot comes
#: from the pitch-up's lift.
#: Found with the step test of ``lta paper`` on the nonlinear plant, one point at a time
#: (alpha 0.03 -> 0.08 at 22.5 m/s took the settling from 67/62 s to 35/38 s; a larger
#: alpha at 12.5-15 m/s overshoots pitch by 34-51 %).
TUNING = {
    4.0: (0.03, 1.0, 1.0),
    6.0: (0.03, 1.0, 1.0),
    8.0: (0.04, 0.8, 1.0),
    10.0: (0.04, 0.6, 0.6),
    12.5: (0.04, 0.5, 0.4),
    15.0: (0.05, 0.4, 0.35),
    17.5: (0.06, 0.35, 0.4),
    20.0: (0.07, 0.3, 0.4),
    22.5: (0.08, 0.3, 0.4),
    25.0: (0.08, 0.3, 0.4),
}

#: :data:`TUNING`'s columns for ``lqi-split`` on bat35, found with ``lta paper``'s step test on
#: the nonlinear plant (the firmware's discrete loop, the schedule's pitch layers) by
#: ``lta tune-split`` (:mod:`tools.design.split_tuning_search`), one wind at a time over
#: alpha x (1, 1.3, 1.7), the altitude integral scale x (0.5, 1, 2) and the pitch one
#: x (0.5, 1, 2) (x 0.25 and 0.12 added at 4 m/s) about :data:`TUNING`'s row, the least
#: change that meets every target (the rows at 8-12.5 and 22.5 m/s already did):
#:
#: * 4-6 m/s: a stronger altitude integral (altitude settling 45 -> 33 s) and pitch integral
#:   (the pitch recovery from the wind step 47 -> 19 s at 4 m/s, 44 -> 39 s at 6 m/s);
#: * 15-20 m/s: alpha x 1.3 with a weaker altitude integral (pitch overshoot 10-14 % ->
#:   6-7 %: the altitude integral's pull during the pitch-up was the overshoot);
#: * 25 m/s: alpha x 1.3 (altitude overshoot 10.5 -> 8.3 %).
SPLIT_TUNING = {
    4.0: (0.03, 0.5, 0.12),
    6.0: (0.03, 0.5, 0.5),
    8.0: (0.04, 0.8, 1.0),
    10.0: (0.04, 0.6, 0.6),
    12.5: (0.04, 0.5, 0.4),
    15.0: (0.065, 0.8, 0.35),
    17.5: (0.078, 0.7, 0.4),
    20.0: (0.091, 0.6, 0.4),
    22.5: (0.08, 0.3, 0.4),
    25.0: (0.104, 0.3, 0.4),
}


# --------------------------------------------------------------------------------------
# The patents' structure: separate loops on the average / fore-aft / left-right tether
# rates, each an LQ servo with its own degree of stability and a sensor-noise budget.

#: States of the symmetric (longitudinal) motion; the aft pair enters as its half sum.
SYMMETRIC_STATES = ("u", "w", "q", "theta", "x", "z", "lu_fore", "s_fore")
#: States of the antisymmetric (lateral) motion; the aft pair enters as its half difference.
ANTISYMMETRIC_STATES = ("v", "p", "r", "phi", "psi", "y")
AFT_PAIRS = (("lu_aft_stbd", "lu_aft_port"), ("s_aft_stbd", "s_aft_port"))
#: One-sigma noise of each state as the sensors give it (plant_sim.sensors.NOISE: GNSS
#: velocity 0.02 m/s, IMU rates 0.05 deg/s, attitude 0.02 deg, GNSS position 0.02 m; the
#: encoders' lengths and speeds are noise-free): what a state gain turns into winch-command
#: noise (:func:`command_noise`).
STATE_NOISE = {"u": 0.02, "v": 0.02, "w": 0.02, "p": math.radians(0.05),
               "q": math.radians(0.05), "r": math.radians(0.05), "phi": math.radians(0.02),
               "theta": math.radians(0.02), "psi": math.radians(0.02), "x": 0.02, "y": 0.02,
               "z": 0.02}  # fmt: skip
#: Largest winch-command noise (1 sigma, m/s) a loop may make from the sensor noise: 3 % of
#: the 1 m/s speed limit. The LQI of :func:`lqi_design` makes 0.1-2 m/s at 4 m/s wind (its
#: yaw-rate gain of 1300 m/s per rad/s forces the weak weathervane mode to the prescribed
#: decay), which saturates the winches and slackens the lines in flight.
NOISE_BUDGET = 0.03
#: Degree of stability of the lateral (roll / yaw) loop, 1/s: above the issue's 0.02.
LATERAL_ALPHA = 0.025


def mode_transform(state_names, n_inputs: int = 3):
    """(T, Tu, sym, anti): the orthonormal state transform z = T x and input transform
    v = Tu u that split the aft pairs into half sums and half differences (scaled by
    1/sqrt 2 to stay orthonormal), with the index lists of the symmetric and antisymmetric
    coordinates of z. Inputs: v = [fore, aft mean, aft left-right] (Tu orthonormal too).

    A vehicle symmetric about its x-z plane flying at zero roll has no coupling between
    the two sets (the cross blocks of T A T' and T B Tu' vanish; checked by
    :func:`split_lqi_design`).
    """
    names = list(state_names)
    n = len(names)
    t = np.zeros((n, n))
    sym, anti = [], []
    row = 0
    for s in SYMMETRIC_STATES:
        t[row, names.index(s)] = 1.0
        sym.append(row)
        row += 1
    for a, b in AFT_PAIRS:
        t[row, names.index(a)] = t[row, names.index(b)] = 1.0 / math.sqrt(2.0)
        sym.append(row)
        row += 1
    for s in ANTISYMMETRIC_STATES:
        t[row, names.index(s)] = 1.0
        anti.append(row)
        row += 1
    for a, b in AFT_PAIRS:
        t[row, names.index(a)] = 1.0 / math.sqrt(2.0)
        t[row, names.index(b)] = -1.0 / math.sqrt(2.0)
        anti.append(row)
        row += 1
    if row != n:
        raise DesignError(f"mode_transform: expected the 18-state model, got {n} states")
    h = 1.0 / math.sqrt(2.0)
    tu = np.array([[1.0, 0.0, 0.0], [0.0, h, h], [0.0, h, -h]])
    return t, tu, sym, anti


def command_noise(k, state_names) -> np.ndarray:
    """One-sigma winch-command noise (k,) of a state gain k (u = -k x) from
    :data:`STATE_NOISE` (independent sensors: sqrt of diag(k S k'))."""
    sig = np.array([STATE_NOISE.get(s, 0.0) for s in state_names])
    k = np.atleast_2d(np.asarray(k, float))
    return np.sqrt(np.sum((k * sig) ** 2, axis=1))


def _budget_scale(solve, budget: float, lo: float = 1.0, hi: float = 1e5):
    """The smallest input-weight scale s in [lo, hi] whose gain solve(s) makes no more
    command noise than ``budget`` (bisection on log s; the noise falls as s grows)."""
    k, noise = solve(lo)
    if noise <= budget:
        return lo, k
    k_hi, n_hi = solve(hi)
    if n_hi > budget:
        return hi, k_hi
    for _ in range(30):
        mid = math.sqrt(lo * hi)
        k, noise = solve(mid)
        if noise > budget:
            lo = mid
        else:
            hi, k_hi = mid, k
        if hi / lo < 1.05:
            break
    return hi, k_hi


def split_lqi_design(
    trim: Trim,
    *,
    alpha: float = ALPHA,
    lateral_alpha: float = LATERAL_ALPHA,
    noise_budget: float = NOISE_BUDGET,
    lateral_budget: float | None = None,
    feedforward: float = FEEDFORWARD,
    integral_max: dict | None = None,
    tension_dev: float | None = None,
    wind_ff: float = 0.0,
    r_scales: dict | None = None,
    roll_integral: bool = True,
    dt: float = DEFAULT_DT,
    lin: LinearModel | None = None,
    lateral_vehicles: list | None = None,
    lateral_warm=None,
) -> Design:
    """The patents' decoupled structure as two LQ servos (US 9,187,165; US 11,230,391:
    altitude and pitch from the average and fore-aft tether rates, roll from the
    left-right difference), each with its own prescribed degree of stability and input
    weight, assembled into the firmware's one (Kd, Kp, Ki).

    * The model is split by :func:`mode_transform` (symmetric: altitude, pitch; the
      antisymmetric: roll, yaw, sideslip); the cross blocks must be negligible.
    * Each loop's input weight R is scaled up from Bryson's until its sensor-noise command
      (:func:`command_noise`) is at most ``noise_budget`` (m/s, 1 sigma): the trade-off of
      an LQG design against measurement noise, made directly on the firmware's gains.
    * Longitudinal decay ``alpha`` (the step targets want a fast one), lateral decay
      ``lateral_alpha`` (the weathervane mode is weakly controllable at low wind: a fast
      decay there costs very large gains, see :data:`NOISE_BUDGET`).
    * ``r_scales`` {"sym": s, "anti": s}: the loops' input-weight scales, given instead of
      found from the budget (a schedule sharing one scale between its pitch layers was
      tried and decays worse half-way between them; see :func:`_split_schedule`).
    * ``wind_ff`` in [0, 1]: the anemometer feed-forward fraction CTL_WIND_FF the firmware
      flies with (:func:`firmware.controller.wind_feedforward_gain`); stored in ``extra``.
    * ``roll_integral`` False: the lateral loop is a state feedback alone (roll held level
      by its stiffness, no roll set-point), the design's outputs altitude and pitch: where
      the roll response to the left-right input reverses (:func:`roll_static_zero`), a roll
      integral cannot decay.
    * ``lateral_vehicles``: other vehicles (:func:`tools.design.multi_model.sample_vehicles`)
      over which the lateral loop's state gain is then made robust
      (:func:`tools.design.multi_model.robust_row`: the soft minimum of the closed-loop
      decays over this trim's vehicle and those of them whose lines-held motion diverges
      no faster than ``multi_model.MM_GROWTH_MAX``, at this trim's wind, altitude and pitch,
      with this design's lateral command noise and its RMS roll in the Dryden cross gust,
      :func:`~tools.design.multi_model.gust_roll_rms`, as ceilings), the search started also from
      ``lateral_warm`` (the row of the schedule's point before); ``extra["design"]`` is
      then "lqi-split-mm", ``extra["lateral_row"]`` the row.

    Returns
    -------
    Design (three outputs: altitude, pitch, roll); ``extra`` holds ``design``
    ("lqi-split" or "lqi-split-ff"), the two alphas, the two R scales, the command noise.
    """
    lin = linearise(trim) if lin is None else lin
    if not 0.0 <= wind_ff <= 1.0:
        raise DesignError(f"wind_ff: expected a fraction 0..1, got {wind_ff}")
    outputs = OUTPUTS3 if roll_integral else OUTPUTS3[:2]
    rows = lin.output_rows(outputs)
    a, b, c = lin.A, lin.B, lin.C[rows]
    check_stabilisable(a, b)
    ad, bd = discretise(lin, dt)
    q, r = bryson_weights(lin, None)
    if tension_dev is not None:
        t_dev = tension_dev * float(np.min(trim.tension))
        c_t = tension_matrix(trim)
        q = q + c_t.T @ c_t / t_dev**2
    imax = dict(INTEGRAL_MAX, **(integral_max or {}))
    t, tu, sym, anti = mode_transform(lin.state_names)
    adz, bdz = t @ ad @ t.T, t @ bd @ tu.T
    qz, rz = t @ q @ t.T, tu @ r @ tu.T
    cz = c @ t.T
    cross = max(
        np.abs(adz[np.ix_(sym, anti)]).max(),
        np.abs(adz[np.ix_(anti, sym)]).max(),
        np.abs(bdz[np.ix_(sym, [2])]).max(),
        np.abs(bdz[np.ix_(anti, [0, 1])]).max(),
    )
    scale_ref = max(np.abs(adz - np.eye(len(adz))).max(), np.abs(bdz).max())
    if cross > 1e-6 * scale_ref + 1e-12:
        raise DesignError(
            f"the symmetric and lateral motions are coupled at this trim (cross term {cross:.3g})"
            "; the split design needs a trim at zero roll of a symmetric vehicle"
        )  # fmt: skip
    names_z = [None] * len(t)
    for i in range(len(t)):
        j = int(np.argmax(np.abs(t[i])))
        names_z[i] = lin.state_names[j] if np.count_nonzero(t[i]) == 1 else ""
    parts = {"sym": (sym, [0, 1], [0, 1], alpha, noise_budget),
             "anti": (anti, [2], [2] if roll_integral else [], lateral_alpha,
                      noise_budget if lateral_budget is None else lateral_budget)}  # fmt: skip
    n, k_in, m = ad.shape[0], 3, len(outputs)
    kxz, kxiz = np.zeros((k_in, n)), np.zeros((k_in, m))
    info = {}
    for key, (si, ui, yi, al, budget) in parts.items():
        a_s, b_s = adz[np.ix_(si, si)], bdz[np.ix_(si, ui)]
        c_s, q_s, r_s = cz[np.ix_(yi, si)], qz[np.ix_(si, si)], rz[np.ix_(ui, ui)]
        qi = np.diag([1.0 / imax[outputs[j]] ** 2 for j in yi])
        names_s = [names_z[i] for i in si]

        def solve(scale, a_s=a_s, b_s=b_s, c_s=c_s, q_s=q_s, r_s=r_s, qi=qi, al=al, ui=ui,
                  names_s=names_s):  # fmt: skip
            kx, kxi, _ = lqi_gain(a_s, b_s, c_s, q_s, r_s * scale, qi, dt, al)
            # the noise each winch sees: back through the orthonormal input transform
            k_u = tu.T[:, ui] @ kx
            return (kx, kxi), float(np.max(command_noise(k_u, names_s)))

        if r_scales and key in r_scales:  # given (a schedule's layers share one)
            s = float(r_scales[key])
            (kx, kxi), _ = solve(s)
        else:
            s, (kx, kxi) = _budget_scale(solve, budget)
        kxz[np.ix_(ui, si)] = kx
        kxiz[np.ix_(ui, yi)] = kxi
        info[key] = {"alpha": float(al), "r_scale": float(s)}
    kxi = tu.T @ kxiz
    ki = -kxi
    nx, nu = steady_state_map(a, b, c)

    def gains(kxz_):
        kx_ = tu.T @ kxz_ @ t
        kp_ = feedforward * (kx_ @ nx + nu)
        return kx_, feedforward_split(kx_, c, kp_), kp_

    if lateral_vehicles:
        kxz[2, anti], info["anti"]["multi_model"] = _robust_lateral(
            lin, trim, lateral_vehicles, kxz, anti, gains, c, ki, tu, names_z, lateral_warm
        )
    kx, kd, kp = gains(kxz)
    d = _design_from_gains(trim, lin, a, b, c, ad, bd, kx, kd, kp, ki, q, r, outputs, dt,
                           feedforward)  # fmt: skip
    d.extra.update(
        design="lqi-split-mm"
        if lateral_vehicles
        else ("lqi-split-ff" if wind_ff > 0 else "lqi-split"),
        alpha=float(alpha),
        lateral_alpha=float(lateral_alpha),
        loops=info,
        command_noise=command_noise(kx, lin.state_names).tolist(),
        wind_ff=float(wind_ff),
        tension_dev=tension_dev,
        Nx=nx,
        Nu=nu,
        Kx=kx,
    )
    if lateral_vehicles:
        d.extra["lateral_row"] = kxz[2, anti].copy()
    return d


def _robust_lateral(lin, trim, vehicles, kxz, anti, gains, c, ki, tu, names_z, warm=None):
    """The lateral row of ``kxz`` made robust over ``vehicles`` at ``trim``'s point
    (:func:`tools.design.multi_model.robust_row`), and the search's summary."""
    from tools.design import multi_model as mm

    models = [lin, *mm.lateral_models(vehicles, trim.wind_speed, trim.altitude, trim.pitch,
                                      mm.MM_GROWTH_MAX)]  # fmt: skip
    names_anti = [names_z[i] for i in anti]

    def law(theta):  # the firmware's (Kd, Kp) with the lateral row theta
        k = kxz.copy()
        k[2, anti] = theta
        _, kd_, kp_ = gains(k)
        return kd_, kp_

    def decays_of(theta):
        kd_, kp_ = law(theta)
        return np.array([mm.loop_decay_continuous(m, c, kd_, kp_, ki) for m in models])

    def noise_of(theta):
        return float(np.max(command_noise(tu.T[:, [2]] @ theta[None, :], names_anti)))

    b_v, b_vdot = mm.lateral_gust_inputs(trim)
    tau = mm.gust_time_constant(trim)
    roll_row = lin.C[lin.output_rows(["roll"])[0]]

    def gust_of(theta):
        kd_, kp_ = law(theta)
        a_aug, _ = augmented_continuous(lin.A, lin.B, c, kd_, kp_, ki)
        return mm.gust_roll_rms(a_aug, b_v, b_vdot, roll_row, tau)

    from plant_sim.trim import trim as trim_at

    undamped = linearise(
        trim_at(mm.tether_damping_variant(trim.vehicle), trim.wind_speed, trim.altitude, trim.pitch)
    )

    def undamped_decay_of(theta):  # the nominal on a tether with no axial damping
        kd_, kp_ = law(theta)
        return mm.loop_decay_continuous(undamped, c, kd_, kp_, ki)

    theta0 = kxz[2, anti].copy()
    # the nominal's roll in the cross gust no larger than the nominal design's: a search
    # for decay alone found rows that held more vehicles and rolled the nominal over in
    # turbulence (the example campaign's README, "lqi-split-mm", v3)
    ceilings = [("gust_roll", gust_of, gust_of(theta0))]
    # and on an undamped tether the nominal decays as the nominal's floor asks, or as the
    # nominal design's row makes it (MM_TETHER_ZETA_LOW: v4 grew there at 6 m/s)
    d_undamped = undamped_decay_of(theta0)
    floors = [("undamped_tether_decay", undamped_decay_of,
               min(mm.MM_NOMINAL_MIN_DECAY, d_undamped))] if d_undamped > 0 else []  # fmt: skip
    theta, info = mm.robust_row(theta0, decays_of, noise_of, noise_of(theta0),
                                mm.model_weights(len(models)), warm=warm,
                                ceilings=ceilings, floors=floors)  # fmt: skip
    return theta, info


def _design_from_gains(trim, lin, a, b, c, ad, bd, kx, kd, kp, ki, q, r, outputs, dt, ff):
    """A :class:`Design` around gains already found (the reports' matrices filled in)."""
    a_aug, _ = augmented_continuous(a, b, c, kd, kp, ki)
    phi, _ = augmented_discrete(ad, bd, c, kd, kp, ki, dt)
    a_cl = a - b @ kx
    try:
        g0 = dc_gain(a_cl, b, c)
        alloc = input_allocation(g0, outputs)
    except DesignError:
        g0 = np.full((len(outputs), b.shape[1]), np.nan)
        alloc = np.full((b.shape[1], len(outputs)), np.nan)
    try:
        degrees, mk = markov_parameter(a_cl, b, c)
    except DesignError:
        degrees, mk = (0,) * len(outputs), np.full((len(outputs), b.shape[1]), np.nan)
    n = a.shape[0]
    g0d = c @ np.linalg.solve(np.eye(n) - ad + bd @ kx, bd)
    veh = trim.vehicle
    e_lqr = np.linalg.eigvals(a_cl)
    return Design(
        A=a, B=b, C=c, K=kd, Kd=kd, Kp=kp, Ki=ki, allocation=alloc,
        kp_allocation=np.full_like(alloc, np.nan), G0=g0, G0_discrete=g0d, markov=mk,
        relative_degree=degrees, eps=np.full(len(outputs), np.nan),
        p=np.full(len(outputs), ff), normalise_p=False, dt=float(dt), Ad=ad, Bd=bd,
        Q=q, R=r, eig_open=_sorted_eig(a), eig_lqr=e_lqr[np.lexsort((e_lqr.imag, e_lqr.real))],
        eig_closed=_sorted_eig(a_aug), eig_open_discrete=_sorted_eig(ad),
        eig_closed_discrete=_sorted_eig(phi), state_names=tuple(lin.state_names),
        input_names=tuple(lin.input_names), output_names=tuple(outputs), x0=lin.x0.copy(),
        u0=lin.u0.copy(), y0=c @ lin.x0, wind=lin.wind.copy(),
        wind_speed=float(trim.wind_speed), altitude=float(trim.altitude),
        pitch=float(trim.pitch), roll=float(trim.roll),
        speed_limit=float(veh.get("winch", "speed_limit")),
        accel_limit=float(veh.get("winch", "accel_limit")),
    )  # fmt: skip


def schedule_decays(designs, vehicle=None) -> dict[float, dict]:
    """The slowest decay (1/s) at each wind of a schedule, over every point of it and,
    for a schedule over wind and pitch, over the pitch half-way between its layers with
    the gains the firmware interpolates there (:class:`firmware.gain_schedule.
    GainSchedule` on the schedule's own parameters) on the plant linearised at that pitch:
    the interpolation is where a scheduled design can lose its margin.

    Returns
    -------
    dict wind (m/s) -> {"decay_per_s": slowest, "at_pitch_deg": where, "points": [(pitch
    deg, decay), ...]}
    """
    from firmware.gain_schedule import GainSchedule
    from plant_sim.vehicle import load_vehicle
    from tools.design.schedule_builder import closed_loop_decay, schedule_params

    veh = load_vehicle() if vehicle is None else vehicle
    out: dict[float, dict] = {}
    for d in designs:
        e = out.setdefault(float(d.wind_speed), {"points": []})
        e["points"].append((math.degrees(d.pitch), closed_loop_decay(d)))
    pitches = sorted({round(math.degrees(d.pitch), 6) for d in designs})
    if len(pitches) > 1:
        sched = GainSchedule(schedule_params(list(designs)))
        d0 = designs[0]
        for w in out:
            for lo, hi in zip(pitches[:-1], pitches[1:], strict=True):
                mid = 0.5 * (lo + hi)
                dec = interpolated_decay(sched, veh, w, mid, d0.altitude, d0.dt)
                out[w]["points"].append((mid, dec))
    for e in out.values():
        p, dec = min(e["points"], key=lambda t: t[1])
        e["decay_per_s"], e["at_pitch_deg"] = dec, p
    return out
