"""The governor wired into the firmware (``FlightController._governed``), flown in lockstep
on ``tests/data/short.toml`` (8 m/s, a 5 m / 2 deg step at 2 s, noisy sensors):

* on but with nothing to do (floor 0 N, 100 (m/s)/kN: the cap is 1 m/s at 10 N), the
  trajectory is the one with TG_ENABLE 0, bit for bit: the inactive path changes nothing,
  the controller's integral included;
* on with a floor above the trim's tensions (666 / 423 / 423 N at 8 m/s), it reels the
  lines in (at TG_SPD_IN): every line ends above where it is without it, and the commands
  sent are never above the controller's (the cap only takes payout away)."""

import numpy as np
import pytest
from rig_files import DATA, session_params

from plant_sim.scenario import load_scenario
from tools.experiments.run_metrics import read_truth
from tools.rig.closed_loop import run_in_process

SHORT = DATA / "short.toml"


def fly(tmp_path, tmp_path_factory, name, extra, attach=None):
    from firmware.parameters import read_parm

    gains, rig = session_params(tmp_path_factory, SHORT)
    out = tmp_path / name
    values = {**read_parm(gains), **read_parm(rig), **extra}
    run_in_process(load_scenario(SHORT), values, out, attach=attach)
    return out


def test_governor_with_nothing_to_do_is_bit_identical(tmp_path, tmp_path_factory):
    off = fly(tmp_path, tmp_path_factory, "off", {"TG_ENABLE": 0})
    idle = fly(tmp_path, tmp_path_factory, "idle",
               {"TG_ENABLE": 1, "TG_TENS_MIN": 0.0, "TG_FRAC": 0.0, "TG_GAIN": 100.0})  # fmt: skip
    assert (off / "truth.csv").read_bytes() == (idle / "truth.csv").read_bytes()
    assert (off / "firmware_log.csv").read_bytes() == (idle / "firmware_log.csv").read_bytes()


def test_floor_above_trim_reels_the_lines_in(tmp_path, tmp_path_factory):
    seen = []

    def attach(fc):
        orig = fc._governed

        def governed(u):
            sent = orig(u)
            seen.append((np.asarray(u, dtype=np.float64), np.asarray(sent, dtype=np.float64)))
            return sent

        fc._governed = governed

    off = fly(tmp_path, tmp_path_factory, "off", {"TG_ENABLE": 0})
    on = fly(tmp_path, tmp_path_factory, "on", {"TG_ENABLE": 1, "TG_TENS_MIN": 1500.0}, attach)
    t_off, t_on = read_truth(off / "truth.csv"), read_truth(on / "truth.csv")
    names = ("tension_fore_N", "tension_aft_starboard_N", "tension_aft_port_N")
    end = t_on["t_s"] >= 7.0
    for n in names:
        assert np.mean(t_on[n][end]) > np.mean(t_off[n][end]) + 50.0, n
    u = np.array([a for a, _ in seen])
    sent = np.array([b for _, b in seen])
    assert len(seen) > 700
    assert np.all(sent <= u + 1e-7)  # payout only ever taken away
    # and it was: 1 kN under the floor the cap asks for the fastest reel-in, TG_SPD_IN
    # 0.5 m/s, which the controller (its next command ramps from what was sent) then follows
    assert np.mean(np.any(sent < u, axis=1)) > 0.5
    assert np.min(sent) == np.float32(-0.5)


FIRM = {"TG_ENABLE": 1, "TG_FRAC": 0.9}  # a floor at 0.9 of the mean: the aft lines governed


def test_flat_floor_schedule_is_the_unscheduled_floor_bit_for_bit(tmp_path, tmp_path_factory):
    """TG_FRAC_HW equal to TG_FRAC, the schedule at every wind (TG_HW_FROM 0): the floor
    share goes through the schedule each period and the trajectory is the unscheduled one
    (TG_FRAC_HW -1, the default), bit for bit."""
    seen = []

    def attach(fc):
        orig = fc._governed

        def governed(u):
            sent = orig(u)
            seen.append(bool(np.any(sent != u)))
            return sent

        fc._governed = governed

    plain = fly(tmp_path, tmp_path_factory, "plain", FIRM, attach)
    assert np.mean(seen) > 0.1  # the governor acts: the floor share matters
    flat = fly(tmp_path, tmp_path_factory, "flat",
               {**FIRM, "TG_FRAC_HW": 0.9, "TG_HW_FROM": 0.0, "TG_HW_FULL": 0.1})  # fmt: skip
    assert (plain / "truth.csv").read_bytes() == (flat / "truth.csv").read_bytes()
    assert (plain / "firmware_log.csv").read_bytes() == (flat / "firmware_log.csv").read_bytes()


def test_firmware_gives_the_governor_its_filtered_wind(tmp_path, tmp_path_factory):
    """Scheduled from 0.5 at 0 m/s to 0.9 at 20 m/s, the share in force each period is the
    schedule's at the firmware's filtered wind (the gain schedule's, 8 m/s then the 1 m/s
    step at 6 s followed with its 10 s filter): 0.66 at 8 m/s, and it moves with the wind."""
    seen = []

    def attach(fc):
        orig = fc._governed

        def governed(u):
            sent = orig(u)
            seen.append((fc.wind_f, float(fc.governor.floor_frac)))
            return sent

        fc._governed = governed

    sched = {"TG_FRAC": 0.5, "TG_FRAC_HW": 0.9, "TG_HW_FROM": 0.0, "TG_HW_FULL": 20.0}
    fly(tmp_path, tmp_path_factory, "sched", {**FIRM, **sched}, attach)
    assert len(seen) > 700 and all(w is not None for w, _ in seen)
    for wind, frac in seen:
        assert frac == float(np.float32(0.5 + 0.4 * wind / 20.0)), wind
    winds = [w for w, _ in seen]
    assert 0.66 == pytest.approx(seen[0][1], abs=0.01)
    assert max(winds) > min(winds) + 0.05  # the wind step reached the governor
