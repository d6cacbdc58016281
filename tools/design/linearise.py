"""Linearisation of the nonlinear plant about a trim, by central differences of the same code
the simulator runs (:func:`plant_sim.dynamics.derivative`), and the open-loop analysis.

The full linear model has the plant's 18 states (:mod:`plant_sim.state`) and its 3 inputs
(commanded winch line speeds, m/s, positive = paying out)::

    d(dx)/dt = A dx + B du,    dy = C dx,    dx = x - x0,  du = ucmd - 0

with the outputs y = (altitude h = -z, pitch theta, roll phi). The controller is designed on
this full model (:mod:`tools.design.control_design`).

Perturbation sizes
------------------
Each state is perturbed by ``EPS_REL`` (1e-4) times a *characteristic size* of that state
(:data:`STATE_SCALES`: 1 m/s for body velocities and winch speeds, 0.1 rad/s for body rates,
0.1 rad for angles, 1 m for positions and tether lengths), i.e. 1e-4 m/s, 1e-5 rad/s,
1e-5 rad, 1e-4 m. Why these: the truncation error of a central difference is of order
(h / L)^2 where L is the size over which the model bends (a tether length, ~150 m, for
positions and lengths; a radian for angles; the winch and aerodynamic laws are smooth
on the scale of 1 m/s), so it is below 1e-8 relative; the round-off error is of order
eps_mach |f| / h, which for the stiffest entry (the tether force, EA * strain, with strain
computed from two ~150 m lengths) is about 1e-9 N / 1e-4 m, i.e. far below the 1e4 N/m
heave stiffness. A step of 1e-4 m also changes the strain by under 1e-6, well above the
tether's smoothed no-push kink (slack_strain 1e-5 wide) at any trim tension that
:func:`plant_sim.trim.trim` accepts (> 10 N, strain > 3.6e-6 at EA = 2.8e6 N), so the
difference never straddles the kink. A single absolute scale (x0-relative steps) would
have given 1.5e-2 m steps in z and no step at all in the zero-valued rates.

Reduction to the paper's state, eq. (18)
----------------------------------------
:meth:`LinearModel.reduced` gives x_r = (w, p, q, r, z, phi, theta, psi) by *truncation*:
the rows and columns of the eight states are kept and every other state is held at its
trim value: u, v, x, y (the paper's own assumption, Section V.B: "the tethers do not have
direct control over the position in the x and y direction so the velocities u and v have
been neglected"), and the winch subsystem, whose line speed is set equal to its command
(the winch lag residualised, s = ucmd) and whose unstretched lengths l_u are held. So the
reduced B is the direct effect of the line speed on the body (the tethers' Kelvin-Voigt
damping, tension ~ EA t_d d(l - l_u)/dt / l_u). Truncation, not residualisation, because:
the states dropped are not fast (the surge and sway pendulums are the *slowest* modes,
~0.2 rad/s, so setting their derivatives to zero would be wrong), and the winch lengths are
pure integrators (l_u_dot = s), which cannot be residualised at all (A22 is singular). The
consequence, stated plainly: the reduced model keeps the heave/pitch/roll tether modes
(compare its eigenvalues with the full model's) but has lost the winch integrators, the
main path by which the winches move the shroud; the controller is therefore designed on
the full model, and the reduced one is for comparison with the paper only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

# The controlled outputs are the firmware's: one definition, firmware/state_layout.py.
from firmware.state_layout import OUTPUT_NAMES, output_matrix
from plant_sim.dynamics import derivative, loads_report
from plant_sim.integrator import DEFAULT_STEP, integrate
from plant_sim.state import (
    INPUT_NAMES,
    LU0,
    N_INPUT,
    N_STATE,
    N_WIND,
    S0,
    STATE_NAMES,
    WIND_MEAN,
    ZD,
)
from plant_sim.trim import Trim

#: step of the wind for :func:`wind_input`, m/s (the aerodynamic law is smooth on 1 m/s)
WIND_STEP = 1e-3

#: Output units, in the order of :data:`OUTPUT_NAMES`.
OUTPUT_UNITS: tuple[str, ...] = ("m", "rad", "rad")

#: Characteristic size of each state (its unit), from which the difference step is scaled.
STATE_SCALES = np.array(
    [1.0, 1.0, 1.0]  # u, v, w: m/s
    + [0.1, 0.1, 0.1]  # p, q, r: rad/s
    + [0.1, 0.1, 0.1]  # phi, theta, psi: rad
    + [1.0, 1.0, 1.0]  # x, y, z: m
    + [1.0, 1.0, 1.0]  # l_u: m
    + [1.0, 1.0, 1.0]  # s: m/s
)
EPS_REL = 1e-4  # difference step as a fraction of STATE_SCALES

#: States of the paper's reduced model, eq. (18), in its order.
REDUCED_STATES: tuple[str, ...] = ("w", "p", "q", "r", "z", "phi", "theta", "psi")

#: Default bound of :func:`check_against_nonlinear`'s metric (fraction of the linear peak).
CHECK_BOUND = 0.10

# Groups of states by which the modes are named (participation summed over the group).
MODE_GROUPS: dict[str, tuple[str, ...]] = {
    "heave / tether stretch": ("w", "z"),
    "pitch pendulum": ("q", "theta"),
    "roll pendulum": ("p", "phi"),
    "surge": ("u", "x"),
    "sway": ("v", "y"),
    "yaw": ("r", "psi"),
    "winch lag": ("s_fore", "s_aft_stbd", "s_aft_port"),
    "winch integrator": ("lu_fore", "lu_aft_stbd", "lu_aft_port"),
}


@dataclass
class LinearModel:
    """A linear state-space model about a trim: dx' = A dx + B du, dy = C dx.

    Attributes
    ----------
    A : (n, n) ndarray, state matrix (SI units of :mod:`plant_sim.state`, per second)
    B : (n, 3) ndarray, input matrix (per m/s of winch command)
    C : (m, n) ndarray, output matrix (rows: altitude m, pitch rad, roll rad)
    state_names, input_names, output_names : tuple of str, in matrix order
    x0 : (18,) ndarray, the trim state (the full state, also for a reduced model)
    u0 : (3,) ndarray, the trim winch commands (zero: the winches are stopped at trim)
    wind : (4,) ndarray, the trim wind input of the model
    eps_x : (18,) ndarray, the state perturbation steps used
    eps_u : float, the input perturbation step used, m/s
    state_index : tuple of int, indices of the states in the full 18-state vector
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    x0: np.ndarray
    u0: np.ndarray = field(default_factory=lambda: np.zeros(N_INPUT))
    wind: np.ndarray = field(default_factory=lambda: np.zeros(4))
    eps_x: np.ndarray | None = None
    eps_u: float = 1e-4
    state_index: tuple[int, ...] = tuple(range(N_STATE))

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def output_rows(self, outputs) -> list[int]:
        """Indices in :attr:`output_names` of the named outputs (raises KeyError)."""
        rows = []
        for name in outputs:
            if name not in self.output_names:
                raise KeyError(f"unknown output {name!r}; expected one of {self.output_names}")
            rows.append(self.output_names.index(name))
        return rows

    def reduced(self) -> LinearModel:
        """The paper's reduced model, state (w, p, q, r, z, phi, theta, psi) of eq. (18).

        Truncation (see the module docstring): the kept states' rows and columns of A; every
        other state held at trim, except the winch line speed, set to its command (the winch
        lag residualised), so that B_r = A[kept, s] (the damping path of the tethers).
        Outputs keep their meaning (h = -z, theta, phi).
        """
        if self.n_states != N_STATE:
            raise ValueError("reduced(): already a reduced model")
        keep = [STATE_NAMES.index(s) for s in REDUCED_STATES]
        s_idx = [S0 + i for i in range(N_INPUT)]
        a_r = self.A[np.ix_(keep, keep)]
        # s = ucmd in steady state of the lag: s = (B_s / (1 / tau)) ucmd with B_s = 1 / tau.
        lag_gain = -self.B[s_idx, :] / np.diag(self.A[np.ix_(s_idx, s_idx)])[:, None]
        b_r = self.A[np.ix_(keep, s_idx)] @ lag_gain
        c_r = self.C[:, keep]
        return LinearModel(
            A=a_r,
            B=b_r,
            C=c_r,
            state_names=REDUCED_STATES,
            input_names=self.input_names,
            output_names=self.output_names,
            x0=self.x0,
            u0=self.u0,
            wind=self.wind,
            eps_x=self.eps_x,
            eps_u=self.eps_u,
            state_index=tuple(keep),
        )


def default_steps() -> np.ndarray:
    """The default state perturbation steps (18,), :data:`EPS_REL` x :data:`STATE_SCALES`."""
    return EPS_REL * STATE_SCALES


def linearise(trim: Trim, eps_x=None, eps_u: float = 1e-4) -> LinearModel:
    """Linearise the plant about ``trim`` by central differences of
    :func:`plant_sim.dynamics.derivative`, at zero winch commands and the trim wind.

    Parameters
    ----------
    trim : plant_sim.trim.Trim
        The equilibrium (its ``state``, ``wind`` and ``params`` are used).
    eps_x : None, float or (18,) array_like
        State perturbation steps in each state's unit. None: :func:`default_steps`
        (1e-4 of each state's characteristic size); a float: that multiple of
        :data:`STATE_SCALES` instead of 1e-4.
    eps_u : float
        Input perturbation step, m/s (the winch law is linear below its limits, 1 m/s).

    Returns
    -------
    LinearModel
        The full 18-state model with C for (altitude, pitch, roll).

    Examples
    --------
    >>> import math
    >>> from plant_sim.vehicle import load_vehicle
    >>> from plant_sim.trim import trim
    >>> lin = linearise(trim(load_vehicle(), 8.0, 150.0, math.radians(10)))
    >>> lin.A.shape, lin.B.shape, lin.C.shape
    ((18, 18), (18, 3), (3, 18))
    """
    if eps_x is None:
        steps = default_steps()
    elif np.ndim(eps_x) == 0:
        steps = float(eps_x) * STATE_SCALES
    else:
        steps = np.asarray(eps_x, dtype=float).reshape(N_STATE)
    if np.any(steps <= 0) or eps_u <= 0:
        raise ValueError("linearise(): perturbation steps must be positive")
    x0 = np.asarray(trim.state, dtype=float).copy()
    wind = np.asarray(trim.wind, dtype=float).copy()
    prm = trim.params
    u0 = np.zeros(N_INPUT)
    a = np.empty((N_STATE, N_STATE))
    b = np.empty((N_STATE, N_INPUT))
    for j in range(N_STATE):
        xp, xm = x0.copy(), x0.copy()
        xp[j] += steps[j]
        xm[j] -= steps[j]
        a[:, j] = (derivative(xp, u0, wind, prm) - derivative(xm, u0, wind, prm)) / (2.0 * steps[j])
    for j in range(N_INPUT):
        up, um = u0.copy(), u0.copy()
        up[j] += eps_u
        um[j] -= eps_u
        b[:, j] = (derivative(x0, up, wind, prm) - derivative(x0, um, wind, prm)) / (2.0 * eps_u)
    return LinearModel(
        A=a,
        B=b,
        C=output_matrix(),
        state_names=STATE_NAMES,
        input_names=INPUT_NAMES,
        output_names=OUTPUT_NAMES,
        x0=x0,
        u0=u0,
        wind=wind,
        eps_x=steps,
        eps_u=eps_u,
    )


def wind_input(trim: Trim, direction=None, eps: float = WIND_STEP) -> np.ndarray:
    """d(x_dot)/d(wind) (18,) at the trim along ``direction``, by a central difference of
    :func:`plant_sim.dynamics.derivative` at zero winch commands (1/s per m/s, or per m/s^2
    along a rate column).

    Parameters
    ----------
    trim : plant_sim.trim.Trim
    direction : None or (N_WIND,) array_like
        A direction in the wind row of :mod:`plant_sim.state` (None: the mean wind,
        ``WIND_MEAN``). One that reaches past the trim's steady row (the rates, the
        rotational gust) perturbs a full row of zeros there.
    eps : float
        The step, m/s.
    """
    row = np.asarray(trim.wind, dtype=float)
    if direction is None:
        d = np.zeros(len(row))
        d[WIND_MEAN] = 1.0
    else:
        d = np.asarray(direction, dtype=float).reshape(N_WIND)
        if np.any(d[len(row) :] != 0.0):
            row = np.concatenate([row, np.zeros(N_WIND - len(row))])
        d = d[: len(row)]
    u0 = np.zeros(N_INPUT)
    up = derivative(trim.state, u0, row + eps * d, trim.params)
    um = derivative(trim.state, u0, row - eps * d, trim.params)
    return (up - um) / (2.0 * eps)


def _perturbation_vector(perturbation) -> np.ndarray:
    if isinstance(perturbation, dict):
        dx = np.zeros(N_STATE)
        for name, value in perturbation.items():
            if name == "altitude":
                dx[ZD] -= value
            elif name in STATE_NAMES:
                dx[STATE_NAMES.index(name)] += value
            else:
                raise KeyError(f"unknown state {name!r}; expected 'altitude' or {STATE_NAMES}")
        return dx
    dx = np.asarray(perturbation, dtype=float)
    if dx.shape != (N_STATE,):
        raise ValueError(f"perturbation: expected a dict or an (18,) array, got {dx.shape}")
    return dx


def constant_stretch(trim: Trim, perturbation) -> np.ndarray:
    """A body perturbation with the unstretched lengths adjusted so that every tether keeps
    its trim strain: l_u,i = l_i(x0 + dx) / (1 + strain_i at trim).

    Why: the tethers are stiff (EA = 2.8 MN) and their stretch at trim is only 3-5 cm over
    150 m, so moving the body by more than ~1 cm at *fixed* l_u either triples a tension or
    slackens the tether: that is the tension kink, not a small perturbation. At constant
    stretch the same displacement is a small perturbation of the loads, which is what the
    linear model describes (and what the winches do in closed loop).

    Parameters
    ----------
    trim : Trim
    perturbation : dict or (18,) array_like, as for :func:`check_against_nonlinear`
        (any l_u entries given are replaced)

    Returns
    -------
    (18,) ndarray, the state offset dx
    """
    dx = _perturbation_vector(perturbation)
    l0 = loads_report(trim.state, trim.wind, trim.params)["length"]
    l1 = loads_report(trim.state + dx, trim.wind, trim.params)["length"]
    lu0 = trim.state[LU0 : LU0 + N_INPUT]
    strain = (l0 - lu0) / lu0
    dx[LU0 : LU0 + N_INPUT] = l1 / (1.0 + strain) - lu0
    return dx


def check_against_nonlinear(
    trim: Trim,
    lin: LinearModel,
    perturbation,
    duration: float = 60.0,
    *,
    step: float = DEFAULT_STEP,
    record_every: int = 10,
    bound: float = CHECK_BOUND,
) -> dict:
    """Integrate the nonlinear plant and the linear model from the same perturbed trim.

    Both start at x0 + dx with the winches held at zero command; the nonlinear model with
    :func:`plant_sim.integrator.integrate` (RK4 at ``step``), the linear one exactly
    (x_{k+1} = expm(A T) x_k at the recording interval T = step * record_every).

    Metric, per output y (altitude, pitch, roll)::

        error = max_t |y_nl(t) - y_lin(t)| / max_t |y_lin(t) - y0|

    where y_nl and y_lin are the outputs of the two runs and y0 the trim output: the
    largest disagreement over the run as a fraction of the largest linear excursion from
    trim. An output whose linear excursion is below ``floor`` (1e-9 m or rad; e.g. roll
    after a purely longitudinal perturbation) is compared against that floor instead.
    The agreement holds if every ratio is <= ``bound`` (default 10 %).

    Parameters
    ----------
    trim : Trim
    lin : LinearModel
        The full model from :func:`linearise`.
    perturbation : dict or (18,) array_like
        State offsets: {state name or "altitude": value in SI units} or an (18,) vector.
    duration : float, s

    Returns
    -------
    dict
        ``t`` (n,), ``y_nl`` and ``y_lin`` (n, 3) output deviations from trim,
        ``abs_error`` and ``rel_error`` {output: value}, ``peak_linear`` {output: value},
        ``max_rel_error``, ``bound``, ``ok``.
    """
    if lin.n_states != N_STATE:
        raise ValueError("check_against_nonlinear(): needs the full 18-state model")
    dx0 = _perturbation_vector(perturbation)
    n_steps = int(round(duration / step))
    n_steps -= n_steps % record_every
    wind = np.tile(np.asarray(trim.wind, dtype=float), (n_steps, 1))
    xs = integrate(trim.state + dx0, np.zeros((1, N_INPUT)), wind, trim.params, step, record_every)
    t = np.arange(xs.shape[0]) * step * record_every
    y_nl = (xs - trim.state) @ lin.C.T
    phi = scipy.linalg.expm(lin.A * step * record_every)
    dx = np.empty((xs.shape[0], N_STATE))
    dx[0] = dx0
    for k in range(1, xs.shape[0]):
        dx[k] = phi @ dx[k - 1]
    y_lin = dx @ lin.C.T
    floor = 1e-9
    abs_err, rel_err, peak = {}, {}, {}
    for i, name in enumerate(lin.output_names):
        abs_err[name] = float(np.max(np.abs(y_nl[:, i] - y_lin[:, i])))
        peak[name] = float(np.max(np.abs(y_lin[:, i])))
        rel_err[name] = abs_err[name] / max(peak[name], floor)
    worst = max(rel_err.values())
    return {
        "t": t,
        "y_nl": y_nl,
        "y_lin": y_lin,
        "abs_error": abs_err,
        "rel_error": rel_err,
        "peak_linear": peak,
        "max_rel_error": worst,
        "bound": bound,
        "ok": bool(worst <= bound),
    }


def participation_factors(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and normalised participation factors P[i, k] = |w_ik v_ik| of state i
    in mode k (v right, w left eigenvectors, w^T v = 1); each column sums to 1. Unlike raw
    eigenvector entries these do not depend on the states' units."""
    ev, vr = np.linalg.eig(a)
    wl = np.linalg.inv(vr)  # rows: left eigenvectors normalised so that wl @ vr = I
    p = np.abs(vr * wl.T)
    p /= p.sum(axis=0, keepdims=True)
    return ev, p


def name_modes(lin: LinearModel, top: int = 4) -> list[dict]:
    """Name the open-loop modes of ``lin`` by their participation factors.

    Each eigenvalue is given the name of the group of states (:data:`MODE_GROUPS`) with the
    largest summed participation: heave / tether stretch (w, z), pitch pendulum (q, theta),
    roll pendulum (p, phi), surge (u, x), sway (v, y), yaw (r, psi), winch lag (s_i), winch
    integrator (l_u,i). A conjugate pair is one mode: both eigenvalues carry its name.

    Returns
    -------
    list of dict
        Sorted by real part, each with ``eigenvalue`` (complex, 1/s), ``name``,
        ``dominant`` (up to ``top`` state names with participation >= 5 %, largest first),
        ``participation`` {group: share}, ``frequency`` (|lambda|, rad/s), ``damping``
        (-Re / |lambda|; nan at lambda = 0).
    """
    ev, pf = participation_factors(lin.A)
    names = list(lin.state_names)
    modes = []
    for k in np.argsort(ev.real, kind="stable"):
        share = {
            group: float(sum(pf[names.index(s), k] for s in states if s in names))
            for group, states in MODE_GROUPS.items()
        }
        name = max(share, key=share.get)
        order = np.argsort(-pf[:, k])
        dominant = [names[i] for i in order[:top] if pf[i, k] >= 0.05]
        lam = complex(ev[k])
        mag = abs(lam)
        modes.append(
            {
                "eigenvalue": lam,
                "name": name,
                "dominant": dominant,
                "participation": share,
                "frequency": mag,
                "damping": -lam.real / mag if mag > 0 else math.nan,
            }
        )
    return modes


__all__ = [
    "LinearModel",
    "OUTPUT_NAMES",
    "REDUCED_STATES",
    "check_against_nonlinear",
    "constant_stretch",
    "default_steps",
    "linearise",
    "name_modes",
    "wind_input",
    "output_matrix",
    "participation_factors",
]
