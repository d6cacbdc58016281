"""``lta turbulence --pitch``: the sweep's pitch set-point must be one the firmware flies at
every wind of the sweep (its pitch ceiling, by hand from the defaults and under a
``--params`` layer), the pitch error is measured against it, and a flight starts there."""

import json
import math

import numpy as np

from tools.cli import main
from tools.experiments.turbulence import (
    SETPOINT,
    pitch_above_ceiling,
    tension_metrics,
    turbulence_scenario,
)


def test_ceiling_by_hand_from_the_defaults(tmp_path):
    # Defaults: 15 deg up to 6 m/s, falling linearly to 5 deg at 18 m/s. At 17.5 m/s:
    # 15 + (5 - 15) * (17.5 - 6) / (18 - 6) = 5.4167 deg.
    assert pitch_above_ceiling(5.4, [4.0, 17.5]) is None
    assert pitch_above_ceiling(5.0, [18.0, 25.0]) is None  # held at ENV_PITCH_HW
    why = pitch_above_ceiling(5.45, [4.0, 17.5])
    assert why is not None and "17.5 m/s" in why and "5.42 deg" in why
    # 7 deg is inside the ceiling up to 15 + (5 - 15) * (w - 6) / 12 = 7, w = 15.6 m/s
    assert pitch_above_ceiling(7.0, [15.0]) is None
    assert "16 m/s" in pitch_above_ceiling(7.0, [16.0])
    assert "ENV_PITCH_MIN" in pitch_above_ceiling(-1.0, [8.0])
    assert "ENV_PITCH_MIN" in pitch_above_ceiling(math.nan, [8.0])


def test_a_layer_raises_the_ceiling(tmp_path):
    layer = tmp_path / "hw7.parm"
    layer.write_text("ENV_PITCH_HW 7\n")
    assert pitch_above_ceiling(7.0, [17.5, 25.0], [str(layer)]) is None
    assert "25 m/s (7.00 deg" in pitch_above_ceiling(7.5, [25.0], [str(layer)])


def test_pitch_error_against_the_set_point_flown():
    t = np.arange(0.0, 100.0, 1.0)
    truth = {
        "t_s": t, "z": np.full_like(t, -150.0),
        "theta": np.radians(np.where(t < 65, 6.0, 8.0)),  # 35 samples at 6, 35 at 8 deg
        "tension_fore_N": np.full_like(t, 900.0),
        "tension_aft_starboard_N": np.full_like(t, 500.0),
        "tension_aft_port_N": np.full_like(t, 500.0),
    }  # fmt: skip
    assert abs(tension_metrics(truth, pitch=7.0)["pitch_rms_deg"] - 1.0) < 1e-12
    # against the default 5 deg: sqrt((1 + 9) / 2)
    assert abs(tension_metrics(truth)["pitch_rms_deg"] - math.sqrt(5.0)) < 1e-12
    sc = turbulence_scenario(15.0, 1.0, 10.0, 3, pitch=7.0)
    assert sc["initial"]["pitch"] == 7.0 and sc["initial"]["altitude"] == SETPOINT[0]


def test_a_pitch_above_the_ceiling_is_refused_before_any_flight(tmp_path, capsys):
    out = tmp_path / "x"
    rc = main(["turbulence", "--out", str(out), "--winds", "8,17.5", "--pitch", "7"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--pitch 7" in err and "17.5 m/s" in err
    assert not out.exists()


def test_the_flight_starts_and_is_measured_at_the_pitch_asked(tmp_path):
    out = tmp_path / "turb"
    rc = main(["turbulence", "--out", str(out), "--winds", "8", "--scale", "0.5",
               "--minutes", "1", "--seed", "2", "--pitch", "7"])  # fmt: skip
    assert rc == 0
    report = json.loads((out / "turbulence.json").read_text())
    assert "pitch 7 deg" in report["title"]
    row = report["runs"][0]
    # held about 7 deg (a pitch error against 5 deg would be about 2 deg)
    assert row["pitch_rms_deg"] < 1.0
    text = (out / "wind_8" / "scenario.toml").read_text()
    assert "pitch = 7.0" in text


def test_the_vehicle_is_the_one_named(tmp_path, capsys):
    from plant_sim.scenario import load_scenario, write_scenario
    from plant_sim.vehicle import load_vehicle

    sc = turbulence_scenario(8.0, 1.0, 1.0, 1, vehicle="plant_sim/vehicles/bat_paper.toml")
    write_scenario(tmp_path / "s.toml", sc)
    assert load_vehicle(load_scenario(tmp_path / "s.toml").vehicle_file).name == "bat_paper"
    write_scenario(tmp_path / "d.toml", turbulence_scenario(8.0, 1.0, 1.0, 1))
    assert load_scenario(tmp_path / "d.toml").vehicle_file is None  # the default vehicle
    out = tmp_path / "x"
    rc = main(["turbulence", "--out", str(out), "--winds", "8",
               "--vehicle", str(tmp_path / "none.toml")])  # fmt: skip
    assert rc == 2 and "none.toml" in capsys.readouterr().err
    assert not out.exists()
