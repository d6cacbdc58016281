"""lta sensitivity: the derived ranges against independent calculations (the ellipsoid's
k-factors by quadrature, the ring-wing slopes by hand, limit cases), the linear screen
against the schedule's own decay, and the one-line errors."""

import copy
import math

import pytest
from scipy.integrate import quad

from plant_sim.force_ratio import VEHICLES_DIR
from plant_sim.vehicle import load_vehicle, parse_vehicle
from tools import cli
from tools.design.linearise import linearise
from tools.design.schedule_builder import closed_loop_decay
from tools.design.sensitivity import (
    derived_ranges,
    loop_decay,
    munk_pitch_slope,
    nominal_schedule,
    perturbed,
    ring_geometry,
    ring_lift_slopes,
)


def k_factors_by_quadrature(a, b):
    """Lamb's k1, k2 of a prolate spheroid from the ellipsoid integrals (Lamb art. 114),
    alpha0 = a b^2 int dl / ((a^2+l)^1.5 (b^2+l)),
    beta0 = a b^2 int dl / ((a^2+l)^0.5 (b^2+l)^2)."""
    alpha0 = a * b * b * quad(lambda s: 1 / ((a * a + s) ** 1.5 * (b * b + s)), 0, math.inf)[0]
    beta0 = a * b * b * quad(lambda s: 1 / ((a * a + s) ** 0.5 * (b * b + s) ** 2), 0, math.inf)[0]
    return alpha0 / (2 - alpha0), beta0 / (2 - beta0)


def test_munk_slope_of_bat35_by_quadrature():
    veh = load_vehicle()
    a = 10.7 / 2
    b = math.sqrt(3 * 300.0 / (4 * math.pi * a))  # 3.65877 m: same volume
    k1, k2 = k_factors_by_quadrature(a, b)
    # 2 (k2 - k1) V / (A d) with A = 12.6 m^2, d = 4 m
    assert munk_pitch_slope(veh) == pytest.approx(2 * (k2 - k1) * 300.0 / (12.6 * 4.0), rel=1e-7)
    assert 0.29 < k2 - k1 < 0.31  # a/b = 1.46: between the sphere (0) and a/b = 2 (0.49)
    r = derived_ranges(veh)["Cm_alpha"]
    m = munk_pitch_slope(veh)
    assert (r.low, r.high) == pytest.approx((2 * -0.5 - m, m))  # fins x2 .. bare hull
    rn = derived_ranges(veh)["Cn_beta"]
    assert (rn.low, rn.high) == pytest.approx((-m, 2 * 0.5 + m))  # the mirror in yaw


def test_sphere_has_no_munk_moment():
    veh = load_vehicle()
    data = copy.deepcopy(veh.data)
    data["body"]["length"] = 2 * (3 * 300.0 / (4 * math.pi)) ** (1 / 3)  # a = b
    sphere = parse_vehicle(data, "sphere")
    assert munk_pitch_slope(sphere) == pytest.approx(0.0, abs=1e-9)
    r = derived_ranges(sphere)["Cm_alpha"]
    assert (r.low, r.high) == pytest.approx((-1.0, 0.0), abs=1e-9)


def test_ring_wing_slopes_by_hand():
    veh = load_vehicle()
    # bat35: outer frontal area = throat 12.6 + gas 300 / 10.7 = 40.6374 m^2 -> D = 7.19313 m,
    # A = D / l = 0.672255, D l = 76.9665 m^2.
    g = ring_geometry(veh)
    assert g["diameter_m"] == pytest.approx(7.19313, abs=1e-5)
    assert g["reference_is"] == "throat"
    # slender body: pi A / 2 on D l = 2 /rad on the frontal area -> 2 * 40.6374 / 12.6 = 6.45038
    # Fletcher: 2 * 2 pi A / (2 + sqrt(A^2 + 4)) = 8.44826 / 4.10980 = 2.05564 /rad on D l
    #           -> 2.05544 * 76.9665 / 12.6 = 12.5556 /rad on A_throat (bat35's file: 12.6)
    slender, fletcher = ring_lift_slopes(veh)
    assert slender == pytest.approx(6.45038, rel=1e-5)
    assert fletcher == pytest.approx(12.5556, rel=1e-4)
    r = derived_ranges(veh)["CY_beta"]
    assert (r.low, r.high) == pytest.approx((-(2 * 12.5556 - 6.45038), -6.45038), rel=1e-4)
    assert derived_ranges(veh)["cp_dx"].high == pytest.approx(10.7 / 4)
    # bat_paper: A_throat 140.187 is its frontal area (above its 28.04 m^2 gas section):
    # the slender-body slope on it is then exactly 2 /rad
    paper = load_vehicle(VEHICLES_DIR / "bat_paper.toml")
    assert ring_geometry(paper)["reference_is"] == "outer frontal area"
    assert ring_lift_slopes(paper)[0] == pytest.approx(2.0, rel=1e-9)
    # its file value (-12.8433, the paper's lift) stays inside the range
    rp = derived_ranges(paper)["CY_beta"]
    assert rp.low == pytest.approx(-12.8433) and len(set(rp.grid(5))) == 5


def test_linear_screen_matches_the_schedule_decay():
    veh = load_vehicle()
    d = nominal_schedule(veh, [8.0])[8.0]
    from plant_sim.trim import trim

    lin = linearise(trim(veh, 8.0, 150.0, math.radians(10.0)))
    cont, disc = loop_decay(lin, d)
    assert min(cont, disc) == pytest.approx(closed_loop_decay(d), rel=1e-9)
    moved = perturbed(veh, "cp_dx", 1.0)
    assert moved.get("aero", "cp_dx") == 1.0
    assert {k: v for k, v in moved.data["aero"].items() if k != "cp_dx"} == {
        k: v for k, v in veh.data["aero"].items() if k != "cp_dx"
    }


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--winds", "30"], "outside the envelope"),
        (["--points", "2"], "--points"),
        (["--vehicle", "/nonexistent.toml"], "cannot read vehicle file"),
        (["--params", "CL_alpha"], "invalid choice"),
    ],
)
def test_bad_input_one_line_exit_2(tmp_path, capsys, argv, words):
    with pytest.raises(SystemExit) if "--points" in argv or "--params" in argv else _noraise():
        rc = cli.main(["sensitivity", "--out", str(tmp_path / "o"), "--no-fly", *argv])
        assert rc == 2
    err = capsys.readouterr().err.strip()
    assert words in err and len(err.splitlines()) == 1


class _noraise:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_tether_damping_bracket_and_its_section():
    veh = load_vehicle()
    r = derived_ranges(veh)["damping_ratio"]
    assert (r.low, r.nominal, r.high) == (0.0, 0.05, 0.5)
    # 5 points: two below the nominal, two above, evenly: 0, 0.025 | 0.05 | 0.275, 0.5
    assert r.grid(5) == pytest.approx([0.0, 0.025, 0.05, 0.275, 0.5])
    moved = perturbed(veh, "damping_ratio", 0.2)
    assert moved.get("tethers", "damping_ratio") == 0.2
    assert moved.data["aero"] == veh.data["aero"]
    assert {k: v for k, v in moved.data["tethers"].items() if k != "damping_ratio"} == {
        k: v for k, v in veh.data["tethers"].items() if k != "damping_ratio"
    }


def test_tether_modes_take_the_damping_as_stiffness_proportional():
    """The Kelvin-Voigt term is c = tau k on each line (tau = t_d sqrt(l_u)), so along a mode
    whose stiffness is the lines' the damping ratio rises by tau omega / 2 (Rayleigh damping
    proportional to stiffness): from no damping to 0.2, at 8 m/s, each of the three
    tether-body modes (1.4-2 Hz) by that amount, within 10 %."""
    import numpy as np

    from plant_sim.state import LU0
    from plant_sim.trim import trim
    from plant_sim.vehicle import P_TETHER_TD

    veh = load_vehicle()
    modes = {}
    for z in (0.0, 0.2):
        tr = trim(perturbed(veh, "damping_ratio", z), 8.0, 150.0, math.radians(10.0))
        ev = np.linalg.eigvals(linearise(tr).A)
        osc = sorted((e for e in ev if e.imag / (2 * math.pi) > 1.0), key=lambda e: -abs(e))
        assert len(osc) == 3  # the tether-body modes: heave, surge-pitch, sway-roll
        modes[z] = [(abs(e), -e.real / abs(e)) for e in osc]
        if z:
            lu = tr.state[LU0 : LU0 + 3]
            tau = tr.params[P_TETHER_TD] * math.sqrt(float(np.mean(lu)))
    for (w0, z0), (w1, z1) in zip(modes[0.0], modes[0.2], strict=True):
        assert w1 == pytest.approx(w0, rel=0.01)  # the damping hardly moves the frequency
        assert z1 - z0 == pytest.approx(tau * w1 / 2.0, rel=0.1)
