"""The trim's altitude slope d x0 / d h (``plant_sim.trim.altitude_slope``: the
nonlinear model's own answer that the reference feed-forward's linear Nx is checked
against) against the tethers' geometry: with the attitude held, a climb moves every
attachment as the body origin moves, so each tether's length changes by the projection
of that motion on the tether (-e . dp/dh, e from the shroud to its winch), up to its
stretch (T / EA ~ 1e-3 here). z moves by -1 per m, and nothing moves but the downwind
position and the line lengths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plant_sim.state import LU0, XN, ZD
from plant_sim.trim import _tether_geometry, altitude_slope, trim
from plant_sim.vehicle import load_vehicle


@pytest.mark.parametrize("wind, pitch_deg", [(8.0, 10.0), (20.0, 5.0)])
def test_altitude_slope_is_the_climb_along_the_tethers(wind, pitch_deg):
    tr = trim(load_vehicle(), wind, 150.0, math.radians(pitch_deg))
    slope = altitude_slope(tr)
    assert slope[ZD] == pytest.approx(-1.0, abs=1e-6)
    others = [j for j in range(slope.size) if j not in (XN, ZD, LU0, LU0 + 1, LU0 + 2)]
    assert np.max(np.abs(slope[others])) < 1e-5
    assert slope[XN] < -0.05  # downwind is -x here: the climb drifts downwind
    _, e, _, _ = _tether_geometry(tr.state, tr.params)
    dp = slope[XN : ZD + 1]
    by_geometry = -e @ dp  # d(length)/dh of each tether, the winches fixed
    np.testing.assert_allclose(slope[LU0 : LU0 + 3], by_geometry, rtol=0.01)
    # the lines pay out a little more than the climb (they lean downwind)
    assert np.all(slope[LU0 : LU0 + 3] > 1.0)
