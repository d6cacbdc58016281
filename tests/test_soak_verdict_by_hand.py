"""The lockstep soak's verdict (``lta soak`` exit status) on made-up summaries: it passes only
with no error, every fault detected and recovered, no failsafe without a fault, none active
at the end, and the shroud in the air throughout (the plant has no ground)."""

from tools.soak import soak_failures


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
