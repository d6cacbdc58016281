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
a ceiling (so the gains are no noisier on the winches than the design they replace). The
longitudinal loop, the integrators and the feed-forward are the nominal design's.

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
#: the estimated numbers drawn, uniform over ``derived_ranges`` (the tether damping, the
#: fifth number the study moves, does not enter the lateral loop's linear model)
MM_PARAMS = ("cp_dx", "Cm_alpha", "Cn_beta", "CY_beta")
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
#: example campaign's 99 benign vehicles, against 80 with the nominal gains)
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

    Returns
    -------
    theta, info
        The row (``theta0`` itself if no row found is better by the cost and keeps both
        limits) and {"cost0", "cost", "stable0", "stable", "nominal_decay0",
        "nominal_decay", "noise0", "noise", "evaluations"}.
    """  # fmt: skip
    theta0 = np.asarray(theta0, float)
    weights = np.asarray(weights, float)
    if not noise_limit > 0:
        raise ValueError(f"noise_limit: expected > 0, got {noise_limit}")
    evaluations = 0

    def penalised(theta):
        nonlocal evaluations
        evaluations += 1
        dec = decays_of(theta)
        cost = soft_min_cost(dec, weights)
        # the two limits as steep penalties, a thousandth inside them, so that the
        # optimum (on a limit, where it binds) passes the check below
        over = max(0.0, noise_of(theta) / (0.999 * noise_limit) - 1.0)
        short = max(0.0, 1.001 * nominal_min - dec[0])
        return cost + 100.0 * over + 100.0 * short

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
    n1 = noise_of(best_x)
    if n1 > noise_limit * (1 + 1e-9) or d1[0] < nominal_min:
        best_x, d1, n1 = theta0, d0, noise_of(theta0)  # neither limit is ever given up
    info = {
        "cost0": soft_min_cost(d0, weights), "cost": soft_min_cost(d1, weights),
        "stable0": int(np.sum(d0 > 0)), "stable": int(np.sum(d1 > 0)), "models": len(d0),
        "nominal_decay0": float(d0[0]), "nominal_decay": float(d1[0]),
        "noise0": float(noise_of(theta0)), "noise": float(n1), "evaluations": evaluations,
    }  # fmt: skip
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


def loop_decay_continuous(lin, c, kd, kp, ki) -> float:
    """The slowest decay (1/s) of the continuous loop of ``lin`` with the firmware's
    gains (negative: growing); the first of :func:`tools.design.sensitivity.loop_decay`."""
    from tools.design.control_design import augmented_continuous

    a_aug, _ = augmented_continuous(lin.A, lin.B, c, kd, kp, ki)
    return -float(np.max(np.linalg.eigvals(a_aug).real))


__all__ = [
    "MM_GROWTH_MAX", "MM_PARAMS", "MM_SEED", "MM_VEHICLES", "growth_rate", "lateral_models",
    "loop_decay_continuous", "model_weights", "robust_row", "sample_vehicles", "soft_min_cost",
]  # fmt: skip
