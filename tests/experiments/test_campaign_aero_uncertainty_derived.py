"""The default campaign samples the four estimated aerodynamic numbers and the tethers'
axial damping ratio uniformly over the ranges lta sensitivity gives for the campaign's
nominal vehicle (bat35 or another file)."""

from pathlib import Path

import pytest

from plant_sim.force_ratio import VEHICLES_DIR
from plant_sim.vehicle import load_vehicle
from tools.design.sensitivity import SECTIONS, derived_ranges
from tools.experiments.campaign import CampaignError, load_campaign, parse_campaign, sample_run

KEYS = [f"{sec}.{p}" for p, sec in SECTIONS.items()]


def campaign(vehicle_file: str = "", key: str = "aero.Cm_alpha", spec=None):
    return parse_campaign(
        {
            "campaign": {"seed": 3, "duration": 120.0},
            "vehicle": {"file": vehicle_file, "perturb": {key: spec or {"dist": "derived"}}},
        }
    )


def test_example_campaign_draws_the_derived_ranges():
    c = load_campaign("tools/experiments/campaigns/example.toml")
    ranges = derived_ranges(load_vehicle())
    for key in KEYS:
        d = c.perturb[key]
        r = ranges[key.split(".")[1]]
        assert d.kind == "uniform" and (d.params["low"], d.params["high"]) == (r.low, r.high)
    draws = [sample_run(c, i).columns for i in range(40)]
    for key in KEYS:
        r = ranges[key.split(".")[1]]
        vals = [row[f"vehicle.{key}"] for row in draws]
        assert all(r.low <= v <= r.high for v in vals)
        # uniform: both halves of the range are visited in 40 draws
        mid = 0.5 * (r.low + r.high)
        assert any(v < mid for v in vals) and any(v > mid for v in vals)


def test_range_follows_the_nominal_vehicle():
    paper = str(VEHICLES_DIR / "bat_paper.toml")
    c = campaign(paper)
    r = derived_ranges(load_vehicle(paper))["Cm_alpha"]
    assert (
        c.perturb["aero.Cm_alpha"].params["low"],
        c.perturb["aero.Cm_alpha"].params["high"],
    ) == (
        r.low,
        r.high,
    )
    assert sample_run(c, 0).vehicle["aero"]["Cm_alpha"] == pytest.approx(
        sample_run(c, 0).columns["vehicle.aero.Cm_alpha"]
    )


@pytest.mark.parametrize(
    "key, spec, words",
    [
        ("aero.CL_alpha", None, "only for aero.cp_dx"),
        ("tethers.diameter", None, "tethers.damping_ratio"),
        ("aero.cp_dx", {"dist": "derived", "low": 0.0}, "takes no other key"),
    ],
)
def test_derived_misuse_is_a_campaign_error(key, spec, words):
    with pytest.raises(CampaignError, match=words):
        campaign(key=key, spec=spec)


def test_vehicle_option_replaces_the_files_nominal_and_is_in_the_rerun_command():
    paper = str(VEHICLES_DIR / "bat_paper.toml")
    c = load_campaign("tools/experiments/campaigns/example.toml", vehicle=paper)
    default = load_campaign("tools/experiments/campaigns/example.toml")
    # the nominal is bat_paper's, so are the derived ranges and every run's vehicle
    assert c.vehicle_data == load_vehicle(paper).data != default.vehicle_data
    r = derived_ranges(load_vehicle(paper))["Cn_beta"]
    assert (c.perturb["aero.Cn_beta"].params["low"], c.perturb["aero.Cn_beta"].params["high"]) == (
        r.low,
        r.high,
    )
    assert sample_run(c, 0).vehicle["aero"] != sample_run(default, 0).vehicle["aero"]
    # a resumed --out refuses a campaign of the other vehicle (its identity differs)
    assert c.identity() != default.identity()
    assert f"--vehicle {paper} --only 7 --out X" in c.rerun_command("X", 7)
    assert "--vehicle" not in default.rerun_command("X", 7)


def test_vehicle_option_naming_no_file_is_a_campaign_error():
    with pytest.raises(CampaignError, match="--vehicle: nope.toml: no such vehicle file"):
        load_campaign("tools/experiments/campaigns/example.toml", vehicle="nope.toml")


def test_vehicle_option_identity_is_the_same_in_another_checkout(tmp_path, monkeypatch):
    """The stored campaigns flown with --vehicle (results/campaign/bat_paper/) must re-run in
    a checkout at another path: the identity holds the vehicle's path as the campaign file
    reads it, relative to that file, not this machine's absolute path."""
    import shutil

    example = Path(__file__).resolve().parents[2] / "tools/experiments/campaigns/example.toml"

    ids = []
    for where in ("a", "b/deeper"):
        root = tmp_path / where
        (root / "campaigns").mkdir(parents=True)
        (root / "vehicles").mkdir()
        shutil.copy(example, root / "campaigns")
        shutil.copy(VEHICLES_DIR / "bat_paper.toml", root / "vehicles")
        monkeypatch.chdir(root)  # --vehicle given relative to the working directory
        c = load_campaign("campaigns/example.toml", vehicle="vehicles/bat_paper.toml")
        assert c.data["vehicle"]["file"] == "../vehicles/bat_paper.toml"
        assert c.vehicle_file == str(Path("vehicles") / "bat_paper.toml")  # folded, relative
        ids.append(c.identity())
    assert ids[0] == ids[1]
