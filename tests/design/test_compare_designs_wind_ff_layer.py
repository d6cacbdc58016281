"""``lta compare-designs --params`` with a CTL_WIND_FF layer: the step test flies the
anemometer feed-forward the turbulence flights fly (before, it flew the design's own, 0 for
lqi-split, whatever the layer). At 8 m/s the wind step's pitch recovery is the one figure
it moves: the feed-forward starts the winches toward the new wind's trim as the anemometer
sees it, so the recovery is far shorter (measured 30 -> 8 s), while the set-point steps,
made in a steady wind, are flown the same."""

import pytest

from tools.design.compare_designs import run_design


@pytest.fixture(scope="module")
def runs(vehicle, tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp")
    # two winds: the feed-forward needs the schedule's slope dx0/dw between points
    args = (vehicle, [8.0, 10.0], [], 0, [1], 1.0, out)
    return run_design("lqi-split", *args), run_design(
        "lqi-split", *args, layers={"CTL_WIND_FF": 1.0}
    )


def test_the_layer_shortens_the_wind_steps_pitch_recovery(runs):
    base, ff = (r["step"][0]["nonlinear"] for r in runs)
    assert ff["recovery"]["pitch_s"] < 0.5 * base["recovery"]["pitch_s"], (base, ff)
    # the set-point steps come before the wind step: the same flight to there
    assert ff["altitude"]["settling_time"] == pytest.approx(base["altitude"]["settling_time"])
    assert ff["pitch"]["overshoot"] == pytest.approx(base["pitch"]["overshoot"])
