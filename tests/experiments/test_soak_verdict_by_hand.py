"""The lockstep soak's verdict (``lta soak`` exit status) on made-up summaries: it passes only
with no error, every fault detected and recovered, no failsafe without a fault, none active
at the end, and the shroud in the air throughout (the plant has no ground)."""

from tools.experiments.soak import check_faults, soak_failures


def _summary(**over):
    s = {
        "error": None,
        "faults": [],
        "faults_injected": 72,
        "faults_ok": 72,
        "unexplained_failsafes": [],
        "active_at_end": [],
        "altitude_range_m": [117.4, 174.0],
    }
    s.update(over)
    return s


def test_clean_soak_passes():
    assert soak_failures(_summary()) == []


def test_each_failure_is_named():
    assert soak_failures(_summary(faults_ok=70)) == ["2 faults not detected and recovered"]
    assert soak_failures(_summary(unexplained_failsafes=[["attitude inconsistent", 3159.1]])) == [
        "1 failsafes with no fault"
    ]
    assert soak_failures(_summary(active_at_end=["GNSS lost"])) == [
        "failsafes active at the end: GNSS lost"
    ]
    # Every fault detected and recovered, yet the shroud went through the ground: a failure.
    why = soak_failures(_summary(altitude_range_m=[-79.3, 251.7]))
    assert why == ["the shroud reached the ground (lowest altitude -79.3 m)"]


def test_a_crashed_run_reports_only_its_error():
    s = {"error": "RuntimeError: boom"}
    assert soak_failures(s) == ["error: RuntimeError: boom"]


def test_fault_rows_by_hand():
    faults = [
        {"case": "imu_nan", "start": 100.0, "duration": 10.0},
        {"case": "drive_stall", "start": 400.0, "duration": 10.0},
        {"case": "imu_nan", "start": 700.0, "duration": 10.0},
        {"case": "drive_stall", "start": 1000.0, "duration": 10.0},
    ]
    history = {
        # 0.55 s after the start: within the stated 0.6 s (+ one 20 Hz period)
        # 0.75 s: too late
        "IMU lost": [(100.55, 112.0, ""), (700.75, 712.0, "")],
        # the stall shows only while the winches move: 3.6 s (the table states 3.0 s for its
        # 8 m/s climb) is in time, 10.5 s (after the fault's 10 s) is not
        "winch 3 tracking": [(403.6, 407.0, ""), (1010.5, 1014.0, "")],
    }
    rows = check_faults(faults, history, 1300.0)
    assert [r["ok"] for r in rows] == [True, True, False, False]
    assert [r["detected_after_s"] for r in rows] == [0.55, 3.6, 0.75, 10.5]


def test_failsafes_are_explained_by_a_fault_the_turbulence_or_the_weather():
    """By hand: a fault's window runs from its start to a minute after its end; the
    tension rules are the turbulence's; the wind rule is the weather's only while the
    truth's mean wind is within WEATHER_MARGIN of the envelope's top (25 m/s)."""
    import numpy as np

    from tools.experiments.soak import unexplained_failsafes

    truth = {"t_s": np.array([0.0, 100.0, 200.0]), "wind_mean_ref": np.array([12.0, 24.5, 20.0])}
    faults = [{"start": 10.0, "duration": 10.0}]
    history = {
        "GNSS lost": [[15.0, 18.0, ""], [85.0, 90.0, ""]],  # in the window (to 80 s); not
        "tether 2 slack": [[150.0, 153.0, ""]],
        "wind beyond envelope": [[150.0, 170.0, ""], [250.0, 260.0, ""]],  # 24.5, 20 m/s
    }
    unexplained, weather = unexplained_failsafes(history, faults, truth)
    assert unexplained == [("GNSS lost", 85.0), ("wind beyond envelope", 250.0)]
    assert weather == [150.0]
