"""The failsafe manager driven from snapshots alone (``firmware.failsafe``: no bus, no
flight controller, no schedule): a slack tether is detected after FS_TENS_S and relieved
at FS_TENS_SPD, the relief stops as soon as the line is taut and the rule clears
FS_RECOV_S later; a silent drive locks the winches, idles that drive and, once it is heard
again, asks for a bumpless restart from the measured outputs; the wind beyond the envelope
holds the set-point's pitch at FS_ALT_SAFE and, when it drops, leaves the vehicle where it
is; a lost GNSS is the estimator's fallback; with FS_ENABLE 0 the rules report and do
nothing. Times and thresholds are the parameters' defaults, worked out by hand."""

from __future__ import annotations

import dataclasses
import math

import pytest

from firmware.failsafe import DriveTrackInputs, FailsafeInputs, FailsafeManager
from firmware.parameters import ParamStore

PERIOD_US = 50_000  # the failsafe task's 20 Hz
SETPOINT = (150.0, math.radians(6.0), 0.0)


def _inputs(now_us: int, **over) -> FailsafeInputs:
    """A healthy vehicle at ``now_us``: every sensor and drive heard 10 ms ago."""
    base = FailsafeInputs(
        now_us=now_us,
        sensor_age_s={
            s: 0.01
            for s in ("imu_att", "imu_rate", "alt", "gnss_pos", "gnss_vel", "enc1", "enc2", "enc3")
        },
        sensor_why={},
        drive_heartbeat_us=(now_us - 10_000,) * 3,
        drive_error_seen=(0, 0, 0),
        tensions=(900.0, 700.0, 700.0),
        line_slip_m=(0.0, 0.0, 0.0),
        wind_raw=8.0,
        alt_innov=0.0,
        att_innov=0.0,
        gcs_lost=False,
        setpoint=SETPOINT,
    )
    return dataclasses.replace(base, **over)


class Run:
    """A manager fed a snapshot every failsafe period, and the frames of a healthy bus."""

    def __init__(self, **params):
        p = ParamStore()
        for k, v in params.items():
            p.set(k, v)
        self.p = p
        self.fs = FailsafeManager(p, rate=100.0)
        self.now_us = 0
        self.events: list[tuple[int, str, str]] = []
        self.resumes: list[bool] = []
        self.targets: list[tuple] = []
        self.last = None

    def tick(self, **over):
        self.now_us += PERIOD_US
        # The sensors at the loop's 100 Hz (5 frames a period), the anemometer at 10 Hz.
        for k in range(5):
            for name in ("IMU_Attitude", "LoadCell1", "LoadCell2", "LoadCell3"):
                self.fs.on_vehicle_frame(name, self.now_us - 40_000 + 10_000 * k)
        self.fs.on_vehicle_frame("Anemometer", self.now_us - 10_000)
        out = self.fs.step(_inputs(self.now_us, **over))
        self.events += [(self.now_us, sev, text) for text, sev in out.events]
        if out.resume is not None:
            self.resumes.append(out.resume)
        if out.target is not None:
            self.targets.append(out.target)
        if out.derived:
            self.last = out
        return out

    def run(self, seconds: float, **over):
        for _ in range(round(seconds * 1e6 / PERIOD_US)):
            self.tick(**over)

    def said(self, start: str) -> list[tuple[int, str, str]]:
        return [e for e in self.events if e[2].startswith(start)]


def test_a_healthy_vehicle_raises_nothing():
    r = Run()
    r.run(5.0)
    assert r.events == [] and r.fs.status()["active"] == [] and r.fs.failsafe is None
    assert not r.fs.lock and r.fs.relieve == {} and r.fs.target(SETPOINT) == SETPOINT


def test_slack_tether_is_relieved_until_taut_and_clears_after_the_recovery_time():
    r = Run()
    r.run(1.0)
    slack = (900.0, 30.0, 700.0)  # tether 2 below FS_TENS_MIN 50 N
    t0 = r.now_us + PERIOD_US
    r.run(1.0, tensions=slack)
    (t_det, sev, text), *_ = r.said("failsafe: tether 2 slack")
    # Detected at the first tick FS_TENS_S = 0.3 s after the first slack one.
    assert t_det == t0 + 300_000 and sev == "critical"
    assert text == "failsafe: tether 2 slack: tension 30 N < 50 N; action relieve"
    assert r.fs.relieve == {1: -0.2}  # reeled in at FS_TENS_SPD
    assert r.last.failsafe == "tether 2 slack"
    t_taut = r.now_us + PERIOD_US
    r.tick()  # taut again: the relief stops at once, the rule waits out FS_RECOV_S
    assert r.fs.relieve == {} and "tether 2 slack" in r.fs.status()["active"]
    assert r.resumes == [False]  # the PI restarts, not the ramp (no set-point ratchet)
    r.run(4.0)
    ((t_clr, sev, text),) = r.said("failsafe cleared: tether 2 slack")
    assert t_clr == t_taut + 3_000_000 and sev == "notice"
    assert r.fs.failsafe is None and r.last.failsafe is None


def test_silent_drive_locks_idles_it_and_restarts_from_the_measured_outputs():
    r = Run()
    r.run(1.0)
    heard = r.now_us
    # Winch 3's drive falls silent: detected once its heartbeat is older than FS_DRV_TMO.
    for _ in range(40):
        r.tick(drive_heartbeat_us=(r.now_us + PERIOD_US - 10_000,) * 2 + (heard,))
    ((t_det, _, text),) = r.said("failsafe: winch 3 silent")
    assert t_det - heard > 500_000 >= t_det - PERIOD_US - heard  # first tick past 0.5 s
    assert "action lock" in text
    assert r.fs.lock and r.fs.idle_winches == {2} and r.last.failsafe == "winch 3 silent"
    r.run(3.5)  # heard again: clears FS_RECOV_S later, the ramp restarts where it is
    assert not r.fs.lock and r.fs.idle_winches == set() and r.resumes == [True]


def test_wind_beyond_the_envelope_descends_then_stays_at_the_altitude_reached():
    r = Run()
    r.run(1.0)
    r.run(20.0, wind_raw=30.0)  # FS_WIND_MAX 27 m/s through the 5 s low-pass
    assert r.said("failsafe: wind beyond envelope") and r.fs.descend
    alt_safe = r.p["FS_ALT_SAFE"]
    # The pitch held is the set-point's when the rule fired, roll levelled; the operator's
    # target is kept aside.
    assert r.fs.target((170.0, 0.2, 0.1)) == (alt_safe, SETPOINT[1], 0.0)
    reached = (alt_safe + 3.0, SETPOINT[1], 0.0)
    # Below FS_WIND_MAX - FS_WIND_HYS (25 m/s) the rule clears; the target becomes the
    # set-point reached, not the old altitude.
    r.run(30.0, wind_raw=10.0, setpoint=reached)
    assert not r.fs.descend and r.targets == [reached]
    assert r.said("failsafe: staying at the safe altitude")
    assert r.fs.target((170.0, 0.2, 0.1)) == (170.0, 0.2, 0.1)


def test_the_stored_30_s_wind_mean_rides_out_a_gust_and_descends_on_the_mean():
    """``turbulence/wind_mean30.parm`` (FS_WIND_TC 30 s against the default 5 s), from a
    25 m/s mean, by hand (the 20 Hz low-pass is within 0.1 s of the continuous one): a 10 s
    gust to 30 m/s takes the 5 s mean to 25 + 5 (1 - e^-2) = 29.3 m/s, over FS_WIND_MAX
    27, and the 30 s mean to 25 + 5 (1 - e^-1/3) = 26.4 m/s, under it; a mean of 28 m/s
    takes the 30 s one over 27 after 30 ln 3 = 33.0 s."""
    from pathlib import Path

    from firmware.parameters import read_parm

    layer = Path(__file__).resolve().parents[2] / "tools/experiments/results/turbulence"
    slow = read_parm(layer / "wind_mean30.parm")
    assert slow == {"FS_WIND_TC": 30.0}
    for params, descends in (({}, True), (slow, False)):
        r = Run(**params)
        r.run(1.0, wind_raw=25.0)  # the low-pass starts at the first reading
        r.run(10.0, wind_raw=30.0)
        assert bool(r.said("failsafe: wind beyond envelope")) is descends
    r = Run(**slow)
    r.run(1.0, wind_raw=25.0)
    t0 = r.now_us
    r.run(40.0, wind_raw=28.0)
    ((t_det, _, _),) = r.said("failsafe: wind beyond envelope")
    assert 32.9 <= (t_det - t0) * 1e-6 <= 33.1  # the rule has no persistence time


def test_wind_persistence_fs_wind_s_rides_out_a_short_gust():
    """FS_WIND_S: the 5 s mean over FS_WIND_MAX for this long before the descent. By hand,
    at 20 Hz (a = 0.05 / 5 = 0.01 a period), from a 25 m/s mean to 30 m/s: the mean is
    30 - 5 x 0.99^k after k periods, over 27 m/s from k = 51 (0.99^51 = 0.5995 < 0.6), so
    at 2.55 s; with FS_WIND_S 4, 80 periods later, at 6.55 s. A 3 s gust takes the mean to
    30 - 5 x 0.99^60 = 27.26 m/s and back under 27 after 13 periods of 25 m/s (2.26 x
    0.99^13 = 1.98 < 2): over it for 1.1 s, a descent with FS_WIND_S 0 and none with 4.
    The stored layer's 4 s keeps the fault table's storm within its 125 s (123.25 s)."""
    from pathlib import Path

    from firmware.parameters import read_parm

    layer = Path(__file__).resolve().parents[2] / "tools/experiments/results/turbulence"
    assert read_parm(layer / "wind_persist4.parm") == {"FS_WIND_S": 4.0}
    assert ParamStore()["FS_WIND_S"] == 0.0  # the default: at once, as before
    for persist, t_want, gust_descends in ((0.0, 2.55, True), (4.0, 6.55, False)):
        r = Run(FS_WIND_S=persist)
        r.run(1.0, wind_raw=25.0)
        t0 = r.now_us
        r.run(20.0, wind_raw=30.0)
        ((t_det, _, _),) = r.said("failsafe: wind beyond envelope")
        assert (t_det - t0) * 1e-6 == pytest.approx(t_want, abs=1e-9)
        g = Run(FS_WIND_S=persist)
        g.run(1.0, wind_raw=25.0)
        g.run(3.0, wind_raw=30.0)
        g.run(10.0, wind_raw=25.0)
        assert bool(g.said("failsafe: wind beyond envelope")) is gust_descends


def test_lost_gnss_is_the_estimators_fallback():
    r = Run()
    r.run(1.0)
    ages = _inputs(0).sensor_age_s | {"gnss_pos": 0.6, "gnss_vel": 0.6}
    r.tick(sensor_age_s=ages, sensor_why={"gnss_pos": "frozen"})
    ((_, sev, text),) = r.said("failsafe: GNSS lost")
    assert sev == "warning" and text.startswith("failsafe: GNSS lost: gnss_pos frozen for 0.60 s")
    assert r.last.gnss_fallback and not r.last.alt_fallback and not r.last.att_fallback
    assert r.last.failsafe is None  # a fallback flies on: HEARTBEAT not CRITICAL
    assert not r.fs.lock


def test_never_heard_sensor_is_start_up_not_a_fault():
    r = Run()
    ages = _inputs(0).sensor_age_s | {"imu_att": math.inf, "imu_rate": math.inf}
    r.run(2.0, sensor_age_s=ages)
    assert r.said("failsafe: IMU") == []


def test_disabled_failsafes_report_and_do_nothing():
    r = Run(FS_ENABLE=0)
    r.run(1.0)
    r.run(1.0, tensions=(900.0, 30.0, 700.0))
    ((_, _, text),) = r.said("failsafe: tether 2 slack")
    assert text.endswith("action relieve (FS_ENABLE 0: no action)")
    assert r.fs.relieve == {} and not r.fs.lock
    assert r.fs.target((170.0, 0.2, 0.1)) == (170.0, 0.2, 0.1)


def test_drive_tracking_integrates_the_model_minus_the_measured_speed():
    fs = FailsafeManager(ParamStore(), rate=100.0)
    tau, dt = fs.p["WNCH_TAU"], 0.01

    def inputs(sent, measured):
        return DriveTrackInputs(
            now_us=0, armed=True, drive_state=(8, 8, 8), encoder_age_s=(0.0,) * 3,
            line_speed=(measured, 0.0, 0.0), line_speed_sent=(sent, 0.0, 0.0),
        )  # fmt: skip

    # Commanded 0.5 m/s, the drum does not turn: the model's lag 1 - exp(-dt/tau) a tick.
    v_model, track = 0.0, 0.0
    for _ in range(50):
        fs.track_drives(inputs(0.5, 0.0), dt)
        track = track * math.exp(-dt / 5.0) + v_model * dt
        v_model += (1.0 - math.exp(-dt / tau)) * (0.5 - v_model)
    assert fs.track[0] == pytest.approx(track, rel=1e-12) and track > 0.0
    assert fs.v_model[0] == pytest.approx(v_model, rel=1e-12)
    disarmed = dataclasses.replace(inputs(0.5, 0.1), armed=False)
    fs.track_drives(disarmed, dt)
    assert fs.track[0] == 0.0 and fs.v_model[0] == 0.1  # the model restarts at the drum


def test_bus_lost_on_wall_time_locks_and_frames_again_clear_it_without_a_restart():
    r = Run()
    r.run(1.0)
    out = r.fs.bus_lost_wall(_inputs(r.now_us), 0.42)
    ((text, sev),) = out.events
    assert sev == "critical" and text.startswith("failsafe: CAN bus silent: no frame for 0.42 s")
    assert r.fs.lock and r.fs.wall_lost and out.failsafe == "CAN bus silent"
    assert r.fs.bus_lost_wall(_inputs(r.now_us), 0.6).events == []  # raised once
    back = r.fs.bus_back_wall(_inputs(r.now_us), 0.7)
    assert [t for t, _ in back.events] == [
        "failsafe cleared: CAN bus silent: frames again after 0.70 s of wall time"
    ]
    assert not r.fs.lock and back.failsafe is None
    assert back.resume is None  # no control step ran while raised: nothing to restart


def test_stalled_drive_is_retried_with_a_doubling_hold_and_a_healthy_one_starts_afresh():
    """A drive that does not follow its commands locks the winches. While they are locked
    its tracking cannot be seen (the drum follows its zero command either way), so the
    rule clears after FS_RECOV_S of nothing seen and the winches move again; each
    detection within RETRIP_WINDOW_S of the last clear doubles the next hold (3, 6, 12 s
    by hand), and after a healthy minute a new stall starts at 3 s again."""
    from firmware.failsafe import RETRIP_WINDOW_S

    r = Run()
    r.run(1.0)

    def fly(seconds: float, stalled: bool) -> None:
        for _ in range(round(seconds * 1e6 / PERIOD_US)):
            for _ in range(5):  # the control ticks (100 Hz) of one failsafe period
                sent = 0.0 if r.fs.lock else 0.5  # a lock sends zero
                measured = 0.0 if stalled else r.fs.v_model[0]
                r.fs.track_drives(DriveTrackInputs(
                    now_us=r.now_us, armed=True, drive_state=(8, 8, 8),
                    encoder_age_s=(0.01,) * 3, line_speed=(measured, 0.0, 0.0),
                    line_speed_sent=(sent, 0.0, 0.0),
                ), 0.01)  # fmt: skip
            r.tick()

    fly(40.0, stalled=True)
    held = [float(t.split(" after ")[1][:-2]) for _, _, t in r.said("failsafe cleared: winch 1")]
    assert held[:3] == [3.0, 6.0, 12.0]
    detections = r.said("failsafe: winch 1 tracking")
    assert len(detections) == len(held) + 1 and r.fs.lock  # held again at the end
    # Healthy again: the hold in force runs out, then the drive tracks for a minute.
    fly(60.0 + RETRIP_WINDOW_S, stalled=False)
    assert not r.fs.lock and len(r.said("failsafe: winch 1 tracking")) == len(detections)
    n_clear = len(r.said("failsafe cleared: winch 1"))
    fly(6.0, stalled=True)  # a new stall, long after: the first hold again
    new = r.said("failsafe cleared: winch 1")[n_clear:]
    assert [float(t.split(" after ")[1][:-2]) for _, _, t in new] == [3.0]
