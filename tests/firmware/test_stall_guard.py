"""The stall guard (firmware/stall_guard.py): by hand, off by default, its nose-down sign
checked on the plant's own physics, and in the firmware's loop."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from firmware.parameters import ParamStore
from firmware.stall_guard import stall_guard
from plant_sim.integrator import integrate
from plant_sim.scenario import load_scenario
from plant_sim.state import THETA, ZD
from plant_sim.trim import trim
from plant_sim.vehicle import load_vehicle
from plant_sim.wind import WindConfig, wind_series
from tools.experiments.run_metrics import read_truth
from tools.rig.closed_loop import run_in_process

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / "tests" / "data" / "short.toml"
F32 = np.float32


def test_by_hand():
    u = np.array([0.1, 0.2, 0.3], dtype=F32)
    # 16 deg against 13: 3 deg x 0.2 (m/s)/deg = 0.6 m/s; fore -0.6, each aft +0.3
    out = stall_guard(u, math.radians(16.0), 13.0, 0.2, 1.0)
    assert out.dtype == F32
    assert out.tolist() == pytest.approx([-0.5, 0.5, 0.6], abs=1e-6)
    assert float(np.mean(out)) == pytest.approx(float(np.mean(u)), abs=1e-6)  # collective
    assert u.tolist() == pytest.approx([0.1, 0.2, 0.3])  # the law's array untouched


def test_clipped_to_the_speed_limit():
    out = stall_guard(np.array([0.0, 0.9, 0.9], dtype=F32), math.radians(23.0), 13.0, 0.2, 1.0)
    assert out.tolist() == pytest.approx([-1.0, 1.0, 1.0])


@pytest.mark.parametrize(
    "pitch_deg, limit", [(30.0, -1.0), (12.9, 13.0), (13.0, 13.0), (float("nan"), 13.0)]
)
def test_no_action_is_the_same_object(pitch_deg, limit):
    u = np.array([0.1, -0.2, 0.3], dtype=F32)
    assert stall_guard(u, math.radians(pitch_deg), limit, 0.2, 1.0) is u


def test_off_by_default():
    assert ParamStore()["SG_PITCH"] == -1.0


def _pitch_after(u, seconds=3.0):
    """bat_paper from its trim at 8 m/s and 10 deg, steady wind, with the line speed
    commands ``u`` held: the pitch (deg) and the altitude change (m) after ``seconds``."""
    vehicle = load_vehicle(ROOT / "plant_sim/vehicles/bat_paper.toml")
    tr = trim(vehicle, 8.0, 150.0, math.radians(10.0))
    h = 0.002
    grid = np.arange(int(seconds / h)) * h
    wind = wind_series(WindConfig(mean_speed=8.0, reference_height=150.0), grid).model_input()
    ucmd = np.asarray(u, dtype=float).reshape(1, 3)
    xs = integrate(tr.state.copy(), ucmd, wind, tr.params, h, 50)
    return math.degrees(xs[-1, THETA]), -(xs[-1, ZD] - tr.state[ZD])


def test_its_differential_lowers_the_nose_on_the_plant():
    """The sign from the plant's physics, not from the guard: its differential for 18 deg
    (fore reeled in, the aft lines paid out) pitches the shroud down from its 10 deg trim,
    the opposite differential pitches it up, and the collective kept moves the altitude
    far less than the same speed on all three lines would."""
    zero = np.zeros(3, dtype=F32)
    guard = stall_guard(zero, math.radians(18.0), 13.0, 0.1, 1.0)  # [-0.5, 0.25, 0.25]
    pitch_held, _ = _pitch_after(zero)
    pitch_down, dz_guard = _pitch_after(guard)
    pitch_up, _ = _pitch_after(-guard)
    _, dz_collective = _pitch_after(np.full(3, 0.5))
    assert pitch_down < pitch_held - 1.0
    assert pitch_up > pitch_held + 1.0
    assert abs(dz_guard) < 0.5 * abs(dz_collective)


def _fly(params, out, **over):
    run_in_process(load_scenario(SHORT), {**params, **over}, out)
    return read_truth(out / "truth.csv")


def test_in_the_loop(short_values, tmp_path):
    """A limit never reached leaves the flight bit for bit as without the guard; a limit
    under the 5 deg trim (3 deg) reels the fore line in against the aft lines and holds
    the pitch lower."""
    off = _fly(short_values, tmp_path / "off")
    _fly(short_values, tmp_path / "high", SG_PITCH=40.0)
    low = _fly(short_values, tmp_path / "low", SG_PITCH=3.0, SG_GAIN=0.2)
    truth = [(tmp_path / k / "truth.csv").read_bytes() for k in ("off", "high")]
    assert truth[0] == truth[1]
    fore = low["ucmd_fore"] - off["ucmd_fore"]
    aft = low["ucmd_aft_stbd"] - off["ucmd_aft_stbd"]
    assert fore.min() < -0.05 and aft.max() > 0.02
    assert np.mean(low["theta"][-100:]) < np.mean(off["theta"][-100:]) - math.radians(0.3)


def test_the_stored_layer():
    """``turbulence/stall_guard.parm``, flown on both vehicles: 13 deg, 0.2 (m/s)/deg; at
    14 deg the fore line is reeled in 0.2 m/s against the law."""
    store = ParamStore()
    store.load_parm(ROOT / "tools/experiments/results/turbulence/stall_guard.parm")
    p = store.values
    zero = np.zeros(3, dtype=F32)
    assert stall_guard(zero, math.radians(13.0), p["SG_PITCH"], p["SG_GAIN"], 1.0) is zero
    out = stall_guard(zero, math.radians(14.0), p["SG_PITCH"], p["SG_GAIN"], 1.0)
    assert out.tolist() == pytest.approx([-0.2, 0.1, 0.1], abs=1e-6)
