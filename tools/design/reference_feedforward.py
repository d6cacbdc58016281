"""The reference feed-forward's gains of a design: the set-point's equilibrium and the
steady solution of its ramp on the design's linear model (``firmware.controller``).

For x' = A x + B u, y = C x (deviations from the trim) and a set-point r:

* held at dr: the equilibrium x = Nx dr, u = Nu dr with A Nx + B Nu = 0, C Nx = I;
* ramping, r = dr + t dr/dt: the steady solution x = Nx r + Mx dr/dt, u = Nu r + Mu dr/dt
  follows the ramp without output error when A Mx + B Mu = Nx and C Mx = 0.

The firmware's law -Kd (x - x0) + Kp e + ... is at that reference with the feed-forward
``Ka dr + Kv dr/dt``, ``Ka = Kd Nx + Nu``, ``Kv = Kd Mx + Mu`` (Franklin, Powell and
Emami-Naeini, *Feedback control of dynamic systems*, sec. 7.9, for the step; the ramp is
the same construction one order up). On the tethered shroud the ramp's part is the larger:
a climb at 0.5 m/s at 8 m/s wind sits about 9 m further downwind on lines about 2 m longer
than the static trim of its altitude (its relative wind comes from above and lowers the
angle of attack), which the static trims' slope alone does not pay out.
"""

from __future__ import annotations

import numpy as np

from firmware.parameters import N_OUT
from firmware.state_layout import OUTPUT_NAMES
from tools.design.control_design import Design, DesignError
from tools.design.envelope_design import steady_state_map


def ramp_map(a, b, c, nx) -> tuple[np.ndarray, np.ndarray]:
    """(Mx, Mu) with A Mx + B Mu = Nx, C Mx = 0: the state and input offsets of a ramp's
    steady solution per unit rate of each output (least-norm with more inputs than
    outputs).

    Examples
    --------
    An integrator x' = u, y = x: the ramp needs u = dr/dt and no state offset.

    >>> mx, mu = ramp_map([[0.0]], [[1.0]], [[1.0]], [[1.0]])
    >>> float(mx[0, 0]), float(mu[0, 0])
    (0.0, 1.0)
    """
    a, b, c, nx = (np.atleast_2d(np.asarray(v, float)) for v in (a, b, c, nx))
    n, k = b.shape
    m = c.shape[0]
    big = np.block([[a, b], [c, np.zeros((m, k))]])
    rhs = np.vstack([nx, np.zeros((m, m))])
    sol, *_ = np.linalg.lstsq(big, rhs, rcond=None)
    if np.linalg.norm(big @ sol - rhs) > 1e-6 * max(1.0, np.linalg.norm(sol)):
        raise DesignError("no steady solution for a ramped set-point (a zero at s = 0)")
    return sol[:n], sol[n:]


#: The outputs whose set-points are fed forward. Pitch is followed through the schedule's
#: pitch layers (x0 moves with the ramped pitch set-point); feeding its ramp forward as
#: well changed little where flown (lta sim, the hil rehearsals: 8 m/s pitch overshoot
#: 4.9 % instead of 5.2 %, altitude settling 29.5 s instead of 28.6; 15 m/s, a 2 deg step,
#: 72 % instead of 76 %) for gains of up to 135 m/s of line speed per rad/s, so it is left
#: out.
FED_FORWARD = ("altitude",)


def reference_gains(d: Design, outputs=FED_FORWARD) -> tuple[np.ndarray, np.ndarray]:
    """(Ka, Kv), each (3, 3) over the firmware's outputs (altitude, pitch, roll; zero
    columns for an output not fed forward or not controlled): ``Kd Nx + Nu`` and
    ``Kd Mx + Mu`` on the design's continuous model, with the firmware's discrete state
    gain Kd."""
    nx, nu = steady_state_map(d.A, d.B, d.C)
    mx, mu = ramp_map(d.A, d.B, d.C, nx)
    ka = np.zeros((d.Kd.shape[0], N_OUT))
    kv = np.zeros((d.Kd.shape[0], N_OUT))
    for j, name in enumerate(d.output_names):
        if name not in outputs:
            continue
        col = OUTPUT_NAMES.index(name)
        ka[:, col] = d.Kd @ nx[:, j] + nu[:, j]
        kv[:, col] = d.Kd @ mx[:, j] + mu[:, j]
    return ka, kv
