"""Multi-model gains: the split design's left-right (lateral) loop made robust to the
vehicle's estimated aerodynamic numbers.

Why. The example campaign (``tools/experiments/results/campaign/README.md``) draws the four
estimated aerodynamic numbers (cp_dx, Cm_alpha, Cn_beta, CY_beta) uniformly over the
plausible ranges :func:`tools.design.sensitivity.derived_ranges` derives. Of its 200 runs,
99 fly a vehicle whose lines-held motion diverges no faster than the nominal's (0.05 /s);
the nominal design's loop loses 26-30 of those, in every design flown (the paper's,
``lqi-split``, with the kept layers). On the linear model the lost ones are all unstable
with the nominal gains, and the growing mode is lateral: sway, side velocity, roll and the
aft lines' difference. The lateral loop is an LQ servo of the nominal model alone, and a
vehicle with other yaw and pitch stiffness turns its feedback into a drive.

What. A multi-model design in the sense of robust control's sampled-parameter methods
(the "scenario approach" of Calafiore and Campi, IEEE TAC 51, 2006; the multi-model /
simultaneous stabilisation designs of Ackermann's *Robust Control*, ch. 3): the lateral
loop's state gain (one row: the aft left-right input, over the antisymmetric states) is
chosen to maximise a soft minimum of the closed-loop decay over a set of vehicles sampled
from those ranges, the nominal among them, with the nominal's own sensor-noise command as
a ceiling (so the gains are no noisier on the winches than the design they replace), and
the nominal's RMS roll in the Dryden gust across the wind as another (:func:`gust_roll_rms`:
a search for decay alone held more vehicles and rolled the nominal over in turbulence), and
the nominal on an undamped tether's decay as a floor (:func:`tether_damping_variant`: a
search on the vehicle file's tether alone found rows that lean on its damping, and limit
cycled at 6 m/s on zeta 0.02). The longitudinal loop, the integrators and the feed-forward
are the nominal design's.

:func:`robust_row` is the algorithm alone (arrays and callables in, a row out), tested
beside itself on a problem with a hand answer; :func:`sample_vehicles` and
:func:`lateral_models` make its model set; ``envelope_design.split_lqi_design`` (its
``lateral_vehicles``) and the ``lqi-split-mm`` schedule use them.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from plant_sim.errors import TrimError

#: sampled vehicles a point's lateral gain is made robust over (the nominal besides); 30
#: drawn at random left the 5 deg layer's gains fitted to them (65 of the example
#: campaign's 99 benign vehicles stable against 80 with the nominal gains)
MM_VEHICLES = 40
#: their seed: the same seed, the same vehicles and the same gains
MM_SEED = 2027
#: the estimated numbers drawn, uniform over ``derived_ranges``; the tether's damping, the
#: fifth number the study moves, is held by a floor instead (MM_TETHER_ZETA_LOW)
MM_PARAMS = ("cp_dx", "Cm_alpha", "Cn_beta", "CY_beta")
#: the tether's axial damping ratio the lateral row must hold besides the vehicle file's:
#: the low end of the study's range. The aft lines' differential stretch is a lateral
#: mode, so the damping does enter the lateral loop: v4's row, searched on the file's
#: 0.05 alone, grew at -0.136 /s at 6 m/s with 0.02 (a limit cycle, 47-49 % slack in
#: turbulence) where lqi-split's row decays at 0.047 /s whatever the damping
MM_TETHER_ZETA_LOW = 0.0
#: decay (1/s) beyond which a model earns nothing more: the optimiser spends the gains on
#: the models near or past the edge, not on making a well-damped one faster
MM_CAP = 0.05
#: weight of a growing model's growth against a decaying model's decay
MM_GROWTH_WEIGHT = 10.0
#: weight of the nominal vehicle among the models
MM_NOMINAL_WEIGHT = 3.0
#: the sampled vehicles a point is made robust over are those whose motion with the lines
#: held diverges no faster than this (1/s) there: faster ones (a forward aerodynamic
#: centre, a weak yaw stiffness: 0.2-1.4 /s) no winch with a 0.8 s lag holds, and with them
#: in the set the search spent the gains on them (the 5 deg layer then held 70 of the
#: example campaign's 99 benign vehicles, against 80 with the nominal gains); 0.5, with the
#: gust ceiling, lost fewer campaign runs (33 % against 38 %) but left the nominal 1.09 %
#: slack at 25 m/s in turbulence, over the issue's 1 % (results/campaign/README.md, v5)
MM_GROWTH_MAX = 0.2
#: the nominal's decay is kept at least this (1/s; the issue's 0.02 with a margin)
MM_NOMINAL_MIN_DECAY = 0.025


def soft_min_cost(
    decays: np.ndarray,
    weights: np.ndarray,
    cap: float = MM_CAP,
    growth_weight: float = MM_GROWTH_WEIGHT,
) -> float:
    """The cost :func:`robust_row` minimises for a set of closed-loop decays (1/s; negative:
    growing): minus the weighted mean of the decays capped at ``cap``, a growth counted
    ``growth_weight`` times."""  # fmt: skip
    z = np.minimum(decays, cap)
    z = np.where(z < 0.0, growth_weight * z, z)
    return -float(np.sum(weights * z) / np.sum(weights))


def robust_row(
    theta0,
    decays_of,
    noise_of,
    noise_limit: float,
    weights,
    nominal_min: float = MM_NOMINAL_MIN_DECAY,
    starts=(1.0, 0.3, 0.1),
    maxiter: int = 3000,
    warm=None,
    ceilings=(),
    floors=(),
) -> tuple[np.ndarray, dict]:
    """The gain row maximising the soft minimum of the closed-loop decays over the models.

    Parameters
    ----------
    theta0 : (n,) array
        The nominal design's row (the search starts from it and from fractions of it,
        ``starts``).
    decays_of : callable
        ``decays_of(theta) -> (m,) array``: each model's slowest closed-loop decay (1/s)
        with the row ``theta``; model 0 is the nominal.
    noise_of : callable
        ``noise_of(theta) -> float``: the row's one-sigma winch command from sensor noise.
    noise_limit : float
        Its ceiling (> 0).
    weights : (m,) array
        Each model's weight in :func:`soft_min_cost`.
    nominal_min : float
        The nominal's decay is kept at least this.
    warm : (n,) array, optional
        Another start, searched first: the row found at the schedule's point before (the
        previous wind, the same pitch), so that neighbouring points end near each other and
        the gains the firmware interpolates between them keep what each point has (a search
        from the nominal row alone found unrelated optima at neighbouring winds, and the
        interpolated gains lost the robustness of both).
    ceilings : sequence of (name, callable, float)
        Further ceilings kept as the noise's is: ``(name, f, limit)``, ``f(theta) <= limit``
        (the nominal's gust response, :func:`gust_roll_rms`); ``info`` gets ``name + "0"``
        and ``name``.
    floors : sequence of (name, callable, float)
        Floors kept the same way: ``(name, f, limit)``, ``f(theta) >= limit > 0`` (the
        decay of the nominal on an undamped tether, :func:`tether_damping_variant`);
        ``info`` as for the ceilings.

    Returns
    -------
    theta, info
        The row (``theta0`` itself if no row found is better by the cost and keeps both
        limits) and {"cost0", "cost", "stable0", "stable", "nominal_decay0",
        "nominal_decay", "noise0", "noise", "evaluations"}.
    """  # fmt: skip
    theta0 = np.asarray(theta0, float)
    weights = np.asarray(weights, float)
    limits = [("noise", noise_of, noise_limit), *ceilings]
    for i, (name, _, limit) in enumerate(limits):
        if not limit > 0:
            what = "noise_limit" if i == 0 else f"ceilings[{name!r}]"
            raise ValueError(f"{what}: expected a limit > 0, got {limit}")
    for name, _, limit in floors:
        if not limit > 0:
            raise ValueError(f"floors[{name!r}]: expected a limit > 0, got {limit}")
    evaluations = 0

    def penalised(theta):
        nonlocal evaluations
        evaluations += 1
        dec = decays_of(theta)
        cost = soft_min_cost(dec, weights)
        # the limits as steep penalties, a thousandth inside them, so that the optimum
        # (on a limit, where it binds) passes the check below
        short = max(0.0, 1.001 * nominal_min - dec[0])
        if short > 0.0:  # the ceilings' own cost (a gust's Lyapunov) is not spent here
            return cost + 100.0 * short + 100.0
        over = sum(max(0.0, min(f(theta) / (0.999 * lim) - 1.0, 1.0)) for _, f, lim in limits)
        over += sum(max(0.0, min(1.0 - f(theta) / (1.001 * lim), 1.0)) for _, f, lim in floors)
        return cost + 100.0 * over

    best_x, best_f = theta0, penalised(theta0)
    points = [s * theta0 for s in starts]
    if warm is not None:
        points.insert(0, np.asarray(warm, float))
    for x0 in points:
        r = minimize(penalised, x0, method="Nelder-Mead",
                     options={"maxiter": maxiter, "xatol": 1e-6, "fatol": 1e-8})  # fmt: skip
        if r.fun < best_f:
            best_x, best_f = np.asarray(r.x, float), float(r.fun)
    d0, d1 = decays_of(theta0), decays_of(best_x)
    if (d1[0] < nominal_min or any(f(best_x) > lim * (1 + 1e-9) for _, f, lim in limits)
            or any(f(best_x) < lim * (1 - 1e-9) for _, f, lim in floors)):  # fmt: skip
        best_x, d1 = theta0, d0  # no limit is ever given up
    info = {
        "cost0": soft_min_cost(d0, weights), "cost": soft_min_cost(d1, weights),
        "stable0": int(np.sum(d0 > 0)), "stable": int(np.sum(d1 > 0)), "models": len(d0),
        "nominal_decay0": float(d0[0]), "nominal_decay": float(d1[0]),
        "evaluations": evaluations,
    }  # fmt: skip
    for name, f, _ in (*limits, *floors):
        info[name + "0"], info[name] = float(f(theta0)), float(f(best_x))
    return best_x, info


def sample_vehicles(vehicle, n: int = MM_VEHICLES, seed: int = MM_SEED) -> list:
    """``n`` copies of ``vehicle`` with :data:`MM_PARAMS` spread over their
    :func:`~tools.design.sensitivity.derived_ranges` by a Latin hypercube (scipy's
    ``qmc.LatinHypercube(d=4, seed=seed)``: each number's range cut into ``n`` equal
    strata, one vehicle in each, where independent uniform draws leave gaps a few dozen
    vehicles cannot afford)."""
    import copy

    from scipy.stats import qmc

    from plant_sim.vehicle import parse_vehicle
    from tools.design.sensitivity import SECTIONS, derived_ranges

    ranges = derived_ranges(vehicle)
    unit = qmc.LatinHypercube(d=len(MM_PARAMS), seed=seed).random(n)
    out = []
    for k in range(n):
        data = copy.deepcopy(vehicle.data)
        for j, key in enumerate(MM_PARAMS):
            lo, hi = ranges[key].low, ranges[key].high
            data[SECTIONS[key]][key] = float(lo + (hi - lo) * unit[k, j])
        out.append(parse_vehicle(data, f"{vehicle.source} multi-model sample {k}"))
    return out


def tether_damping_variant(vehicle, damping_ratio: float = MM_TETHER_ZETA_LOW):
    """``vehicle`` with its tether's axial damping ratio set to ``damping_ratio``."""
    import copy

    from plant_sim.vehicle import parse_vehicle

    data = copy.deepcopy(vehicle.data)
    data["tethers"]["damping_ratio"] = float(damping_ratio)
    return parse_vehicle(data, f"{vehicle.source} with tether damping {damping_ratio:g}")


def lateral_models(
    vehicles, wind: float, altitude: float, pitch: float, growth_max: float = np.inf
) -> list:
    """The linear models of ``vehicles`` at one trim (wind m/s, altitude m, pitch rad); a
    vehicle with no trim there, or whose motion with the lines held grows faster than
    ``growth_max`` (1/s: the largest real part of its A), is left out."""  # fmt: skip
    from plant_sim.trim import trim
    from tools.design.linearise import linearise

    out = []
    for v in vehicles:
        try:
            lin = linearise(trim(v, float(wind), float(altitude), float(pitch)))
        except TrimError:
            continue
        if growth_rate(lin) <= growth_max:
            out.append(lin)
    return out


def growth_rate(lin) -> float:
    """The fastest growth (1/s) of a linear model's motion with its inputs held (the winch
    commands zero: the lines held): the largest real part of its A (negative: every mode
    decays)."""
    return float(np.max(np.linalg.eigvals(lin.A).real))


def model_weights(n_models: int) -> np.ndarray:
    """The weights of a model set whose first model is the nominal (:data:`MM_NOMINAL_WEIGHT`),
    the others 1."""
    w = np.ones(n_models)
    w[0] = MM_NOMINAL_WEIGHT
    return w


def lateral_gust_inputs(tr) -> tuple[np.ndarray, np.ndarray]:
    """(B_v, B_vdot), each (18,): d(x_dot)/d(v_g) and d(x_dot)/d(dv_g/dt) at the trim ``tr``,
    v_g the horizontal gust across the mean wind (m/s, positive to the wind's right: the
    unit vector (-d_E, d_N) of the wind's (d_N, d_E)), by
    :func:`tools.design.linearise.wind_input` along the gust's columns of a full wind row
    (the rate enters through the added mass's fluid-acceleration force)."""
    from plant_sim import vehicle as vp
    from plant_sim.state import N_WIND, WIND_DTE, WIND_DTN, WIND_TE, WIND_TN
    from tools.design.linearise import wind_input

    d_n, d_e = float(tr.params[vp.P_WIND_DIR]), float(tr.params[vp.P_WIND_DIR + 1])
    out = []
    for col_n, col_e in ((WIND_TN, WIND_TE), (WIND_DTN, WIND_DTE)):
        direction = np.zeros(N_WIND)
        direction[col_n], direction[col_e] = -d_e, d_n
        out.append(wind_input(tr, direction))
    return out[0], out[1]


def gust_time_constant(tr) -> float:
    """tau = L_v / V (s) of the cross gust at the trim ``tr``: the MIL-F-8785C scale length
    at the trim's altitude (:func:`plant_sim.wind.dryden_parameters`) over its wind."""
    from plant_sim.wind import dryden_parameters

    return dryden_parameters(float(tr.altitude), 1.0)["L_v"] / float(tr.wind_speed)


def lateral_gust_filter(tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_g, B_g, C_g) of the Dryden lateral gust of unit intensity: v_g = C_g z,
    z' = A_g z + B_g w with w unit white noise, whose spectrum is MIL-F-8785C's
    sigma^2 tau / pi (1 + 3 (tau omega)^2) / (1 + (tau omega)^2)^2, tau = L_v / V, at
    sigma 1 (so that the variance of v_g is 1 m^2/s^2): the shape
    (1 + sqrt(3) tau s) / (1 + tau s)^2 times sqrt(tau): the shape's squared gain
    integrates to pi / tau over 0..inf, and unit white noise through k H has the variance
    k^2 / tau."""
    if not tau > 0:
        raise ValueError(f"tau: expected a time constant > 0 s, got {tau}")
    a = -1.0 / tau
    a_g = np.array([[a, 0.0], [1.0 / tau, a]])
    # sqrt(3) / (1 + tau s) + (1 - sqrt(3)) / (1 + tau s)^2 on the cascade's two lags
    c_g = np.array([[np.sqrt(3.0), 1.0 - np.sqrt(3.0)]])
    b_g = np.array([[np.sqrt(tau) / tau], [0.0]])
    return a_g, b_g, c_g


def gust_roll_rms(a_aug: np.ndarray, b_v: np.ndarray, b_vdot: np.ndarray, roll_row: np.ndarray,
                  tau: float) -> float:  # fmt: skip
    """RMS roll (rad) of a closed loop ``a_aug`` (its first 18 states the plant's) in the
    Dryden lateral gust of unit intensity (:func:`lateral_gust_filter`), entering through
    ``b_v`` and ``b_vdot`` (:func:`lateral_gust_inputs`): the H2 norm from the gust's white
    noise to ``roll_row`` (a row over the plant's states), from the loop's and the filter's
    joint Lyapunov equation. ``inf`` when the loop does not decay."""
    from scipy.linalg import solve_continuous_lyapunov

    if np.max(np.linalg.eigvals(a_aug).real) >= 0.0:
        return float("inf")
    a_g, b_g, c_g = lateral_gust_filter(tau)
    n, ng = a_aug.shape[0], a_g.shape[0]
    bv = np.zeros(n)
    bv[: len(b_v)] = b_v
    bdv = np.zeros(n)
    bdv[: len(b_vdot)] = b_vdot
    # the gust's rate dv_g/dt = C_g (A_g z + B_g w): part of it white, straight into x'
    a = np.block([[a_aug, np.outer(bv, c_g[0]) + np.outer(bdv, c_g[0] @ a_g)],
                  [np.zeros((ng, n)), a_g]])  # fmt: skip
    b = np.concatenate([bdv * float(c_g[0] @ b_g[:, 0]), b_g[:, 0]])[:, None]
    p = solve_continuous_lyapunov(a, -b @ b.T)
    row = np.zeros(n + ng)
    row[: len(roll_row)] = roll_row
    return float(np.sqrt(max(row @ p @ row, 0.0)))


def loop_decay_continuous(lin, c, kd, kp, ki) -> float:
    """The slowest decay (1/s) of the continuous loop of ``lin`` with the firmware's
    gains (negative: growing); the first of :func:`tools.design.sensitivity.loop_decay`."""
    from tools.design.control_design import augmented_continuous

    a_aug, _ = augmented_continuous(lin.A, lin.B, c, kd, kp, ki)
    return -float(np.max(np.linalg.eigvals(a_aug).real))


__all__ = [
    "MM_GROWTH_MAX", "MM_PARAMS", "MM_SEED", "MM_VEHICLES", "growth_rate", "gust_roll_rms",
    "gust_time_constant", "lateral_gust_filter", "lateral_gust_inputs", "lateral_models",
    "loop_decay_continuous", "model_weights", "robust_row", "sample_vehicles", "soft_min_cost",
]  # fmt: skip
