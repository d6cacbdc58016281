"""Fixed-step RK4 integration of the plant.

Default step 5 ms: two plant steps per 100 Hz control period. The stiffest mode of the
default vehicle is the tethers' axial (heave) mode, about 11 rad/s at 150 m and 30 rad/s at
20 m; RK4 is stable for omega h < 2.8 and accurate to a fraction of a percent at
omega h < 0.2. A fixed step keeps runs bit-for-bit reproducible and the tether's
smoothed no-push kink harmless.
"""

from __future__ import annotations

import numpy as np

from .dynamics import derivative_into, make_workspace
from .jit import jit
from .state import N_STATE

DEFAULT_STEP = 0.005  # s


@jit
def rk4_step(x, ucmd, wind, prm, h):
    """One classical Runge-Kutta step of length h (s); inputs and wind held over the step."""
    x_next = np.empty(N_STATE)
    rk4_step_into(x, ucmd, wind, prm, h, make_workspace(), x_next)
    return x_next


@jit
def rk4_steps(x, ucmd, wind, first, n, prm, h):
    """``n`` :func:`rk4_step` calls in one, the wind of step j from row ``first + j`` of
    ``wind``: the same arithmetic (the same workspace-filling steps); returns a new state,
    ``x`` left as it was."""
    ws = make_workspace()
    cur = x.copy()
    nxt = np.empty(N_STATE)
    for j in range(n):
        rk4_step_into(cur, ucmd, wind[first + j], prm, h, ws, nxt)
        cur, nxt = nxt, cur
    return cur


@jit
def rk4_step_into(x, ucmd, wind, prm, h, ws, x_next):
    """:func:`rk4_step` writing into x_next, with the scratch arrays of make_workspace()."""
    loads, tension, length, rot, k, xt = ws
    n = x.shape[0]
    derivative_into(x, ucmd, wind, prm, loads, tension, length, rot, k[0])
    for j in range(n):
        xt[j] = x[j] + 0.5 * h * k[0, j]
    derivative_into(xt, ucmd, wind, prm, loads, tension, length, rot, k[1])
    for j in range(n):
        xt[j] = x[j] + 0.5 * h * k[1, j]
    derivative_into(xt, ucmd, wind, prm, loads, tension, length, rot, k[2])
    for j in range(n):
        xt[j] = x[j] + h * k[2, j]
    derivative_into(xt, ucmd, wind, prm, loads, tension, length, rot, k[3])
    for j in range(n):
        x_next[j] = x[j] + (h / 6.0) * (k[0, j] + 2.0 * k[1, j] + 2.0 * k[2, j] + k[3, j])


@jit
def integrate(x0, ucmd, wind, prm, h, record_every):
    """Integrate len(wind) steps from x0 with the winch commands ucmd (N, 3) and the wind
    (N, 4) held per step; returns the states every ``record_every`` steps, x0 first.

    Parameters
    ----------
    x0 : (18,) initial state
    ucmd : (N, 3) or (1, 3) winch commands, m/s (one row: held for the whole run)
    wind : (N, 4) wind input per step (mean at reference height, turbulence NED)
    prm : parameter array
    h : float, step, s
    record_every : int, steps between recorded states
    """
    n = wind.shape[0]
    out = np.empty((n // record_every + 1, N_STATE))
    ws = make_workspace()
    x = x0.copy()
    x_next = np.empty(N_STATE)
    out[0] = x
    j = 1
    hold = ucmd.shape[0] == 1
    for k in range(n):
        rk4_step_into(x, ucmd[0] if hold else ucmd[k], wind[k], prm, h, ws, x_next)
        x, x_next = x_next, x
        if (k + 1) % record_every == 0:
            out[j] = x
            j += 1
    return out
