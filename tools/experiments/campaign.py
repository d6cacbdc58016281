"""``lta campaign``: Monte Carlo campaigns of the in-process closed loop on Dask.

A campaign file (TOML, see ``tools/experiments/campaigns/example.toml``) describes the
distributions of the
wind (mean speed, turbulence, shear, gusts and steps), of fault injections (``[[faults]]``
templates, each with a probability) and of the vehicle's uncertainty around the nominal
vehicle file (mass, volume, helium purity, aerodynamic coefficients, tether stiffness,
winch time constant, ...), the operator's mission and what counts as a success.

Run ``i`` draws its inputs from ``numpy.random.default_rng([campaign_seed, i])`` in a fixed
order (scenario seed, wind, gusts, steps, faults, vehicle), so any run can be re-run alone
(``lta campaign FILE --only i --out DIR``) and gives the same row. Each run is the
in-process closed loop of ``lta sim --scenario`` (the same firmware and plant code on a
python-can ``virtual`` bus, lockstep): the firmware flies the gain schedule designed once
per campaign for the *nominal* vehicle (``OUT/gains.parm``), with the rig calibration
(encoder zeros) of the trim of the run's *true*, perturbed vehicle.

Runs execute on Dask (a ``LocalCluster`` on 127.0.0.1 by default, or an existing
scheduler); rows are appended to ``OUT/runs.csv`` as they finish (flushed one by one), so a
stopped campaign resumes where it stopped; at the end the table is rewritten sorted by
index and the report (``OUT/report.md``, ``report.json`` and plots) is written.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import json
import logging
import math
import os
import tempfile
import time
import tomllib
import traceback
import uuid
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from plant_sim.errors import PlantError
from plant_sim.vehicle import SCHEMA
from tools.cli_args import PARAMS_HELP, nonnegative_int, positive_int

log = logging.getLogger("campaign")

RUNS_CSV = "runs.csv"
GAINS = "gains.parm"
IDENTITY = "campaign.json"
# N: a campaign run fails on a tether this close to unloaded (its "slack" column and the
# allow_slack criterion). Deliberately not the firmware's slack threshold FS_TENS_MIN
# (50 N, tools.experiments.run_metrics.SLACK_TENSION_N): that is a margin the failsafe
# keeps, this is a line that has gone limp.
UNLOADED_TENSION_N = 1.0
DEFAULT_WIND_RANGE = (4.0, 25.0)  # m/s: the gain schedule's envelope
DISTS = {
    "fixed": ({"value"}, set()),
    "uniform": (set(), {"low", "high", "rel"}),
    "normal": (set(), {"mean", "sigma", "rel_sigma"}),
    "lognormal": ({"mu", "sigma"}, set()),
    "weibull": ({"shape", "scale"}, set()),
    "choice": ({"values"}, {"weights"}),
}
SUCCESS_DEFAULTS = {
    "altitude_band": 5.0,  # m: |altitude - target| after evaluate_after
    "evaluate_after": 60.0,  # s after the last set-point (the settling allowance)
    "max_tension_fraction": 1.0,  # of the tethers' working load
    "allow_slack": False,  # a slack tether (tension < 1 N) is a failure
    "settling_band": 0.02,  # fraction of the step: the settling-time band
    "max_settling_time": math.inf,  # s: inf = not a criterion
}
WIND_KEYS = ("mean_speed", "turbulence_scale", "shear_exponent", "from_direction")
WIND_DEFAULTS = {
    "mean_speed": 8.0,
    "turbulence_scale": 0.0,
    "shear_exponent": 0.143,
    "from_direction": 0.0,
}


class CampaignError(PlantError):
    """A campaign file or output directory that cannot be used (the message says why)."""


# ------------------------------------------------------------------------ distributions


@dataclass(frozen=True)
class Dist:
    """One distribution of a campaign file: a plain value, or a table with ``dist``.

    Forms: ``{dist = "fixed", value = X}``; ``uniform`` (``low``, ``high``; or ``rel``:
    nominal (1 + U(-rel, rel))); ``normal`` (``sigma`` about ``mean``, default the nominal;
    or ``rel_sigma``: nominal (1 + N(0, rel_sigma))); ``lognormal`` (``mu``, ``sigma``);
    ``weibull`` (``shape`` k, ``scale`` c); ``choice`` (``values``, optional ``weights``).
    ``min`` / ``max`` truncate (drawn again, at most 100 times, then clipped).
    """

    where: str
    kind: str
    params: dict
    lo: float | None = None
    hi: float | None = None

    @property
    def random(self) -> bool:
        return self.kind not in ("fixed",)

    def draw(self, rng: np.random.Generator, nominal: float | None = None):
        if self.kind == "fixed":
            return self.params["value"]
        v = self._once(rng, nominal)
        if self.kind == "choice" or (self.lo is None and self.hi is None):
            return v
        lo = -math.inf if self.lo is None else self.lo
        hi = math.inf if self.hi is None else self.hi
        for _ in range(100):
            if lo <= v <= hi:
                return v
            v = self._once(rng, nominal)
        return float(min(max(v, lo), hi))

    def _once(self, rng, nominal):
        p = self.params
        if self.kind == "uniform":
            if "rel" in p:
                return float(self._nominal(nominal) * (1.0 + rng.uniform(-p["rel"], p["rel"])))
            return float(rng.uniform(p["low"], p["high"]))
        if self.kind == "normal":
            if "rel_sigma" in p:
                return float(self._nominal(nominal) * (1.0 + rng.normal(0.0, p["rel_sigma"])))
            mean = p["mean"] if "mean" in p else self._nominal(nominal)
            return float(rng.normal(mean, p["sigma"]))
        if self.kind == "lognormal":
            return float(rng.lognormal(p["mu"], p["sigma"]))
        if self.kind == "weibull":
            return float(p["scale"] * rng.weibull(p["shape"]))
        if self.kind == "choice":
            values = p["values"]
            w = p.get("weights")
            probs = None if w is None else np.asarray(w, float) / float(np.sum(w))
            return values[int(rng.choice(len(values), p=probs))]
        raise AssertionError(self.kind)

    def _nominal(self, nominal):
        if nominal is None:
            raise CampaignError(f"{self.where}: a relative distribution needs a nominal value")
        return float(nominal)


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def parse_dist(where: str, spec, *, relative_ok: bool = False) -> Dist:
    """A :class:`Dist` from a campaign file's value (a number or a ``dist`` table)."""
    if not isinstance(spec, dict):
        return Dist(where, "fixed", {"value": spec})
    kind = spec.get("dist")
    if kind not in DISTS:
        raise CampaignError(f"{where}: dist: expected one of {sorted(DISTS)}, got {kind!r}")
    required, optional = DISTS[kind]
    allowed = required | optional | {"dist", "min", "max"}
    unknown = sorted(set(spec) - allowed)
    if unknown:
        raise CampaignError(f"{where}: unknown key {unknown[0]!r}; expected {sorted(allowed)}")
    missing = sorted(required - set(spec))
    if missing:
        raise CampaignError(f"{where}: {kind}: missing key {missing[0]!r}")
    params = {k: spec[k] for k in spec if k not in ("dist", "min", "max")}
    if kind == "uniform":
        if "rel" in params:
            if not relative_ok or set(params) != {"rel"}:
                raise CampaignError(f"{where}: uniform: rel (alone) only for a vehicle value")
        elif set(params) != {"low", "high"}:
            raise CampaignError(f"{where}: uniform: expected low and high (or rel)")
    if kind == "normal":
        if "rel_sigma" in params:
            if not relative_ok or set(params) != {"rel_sigma"}:
                raise CampaignError(f"{where}: normal: rel_sigma (alone) only for a vehicle value")
        elif "sigma" not in params or ("mean" not in params and not relative_ok):
            raise CampaignError(f"{where}: normal: expected mean and sigma (or rel_sigma)")
    if kind == "choice":
        vals = params["values"]
        if not isinstance(vals, list) or not vals:
            raise CampaignError(f"{where}: choice: values: expected a non-empty array")
        w = params.get("weights")
        if w is not None and (
            not isinstance(w, list)
            or len(w) != len(vals)
            or not all(_is_number(x) and x >= 0 for x in w)
            or sum(w) <= 0
        ):
            raise CampaignError(f"{where}: choice: weights: expected one number >= 0 per value")
    else:
        for k, v in params.items():
            if not _is_number(v):
                raise CampaignError(f"{where}: {k}: expected a finite number, got {v!r}")
        for k in ("sigma", "rel_sigma", "rel", "shape", "scale"):
            if k in params and params[k] < 0:
                raise CampaignError(f"{where}: {k}: expected a number >= 0, got {params[k]!r}")
        if kind == "uniform" and "low" in params and params["low"] > params["high"]:
            raise CampaignError(f"{where}: uniform: low > high")
    lo, hi = spec.get("min"), spec.get("max")
    for name, b in (("min", lo), ("max", hi)):
        if b is not None and not _is_number(b):
            raise CampaignError(f"{where}: {name}: expected a finite number, got {b!r}")
    if lo is not None and hi is not None and lo > hi:
        raise CampaignError(f"{where}: min > max")
    return Dist(
        where,
        kind,
        params,
        None if lo is None else float(lo),
        None if hi is None else float(hi),
    )


# ------------------------------------------------------------------------ campaign file


@dataclass(frozen=True)
class Template:
    """A gust, wind step or fault template: a probability and its keys' distributions."""

    where: str
    probability: float
    keys: dict  # key -> Dist (sampled) or plain value (copied through)

    def draw(self, rng: np.random.Generator) -> dict | None:
        """Always consumes the same draws (so later draws do not depend on whether it
        fires); returns the sampled table, or None when it does not fire."""
        fires = bool(rng.random() < self.probability)
        out = {}
        for k, v in self.keys.items():
            x = v.draw(rng) if isinstance(v, Dist) else copy.deepcopy(v)
            out[k] = float(x) if isinstance(x, int | float) and not isinstance(x, bool) else x
        return out if fires else None


@dataclass(frozen=True)
class Campaign:
    """A validated campaign file (see ``tools/experiments/campaigns/example.toml``)."""

    path: str
    data: dict  # the parsed file (for the identity of an output directory)
    name: str
    seed: int
    runs: int
    duration: float
    control_rate: float
    sensor_noise: bool
    vehicle_file: str | None
    vehicle_data: dict  # the nominal vehicle, parsed
    perturb: dict  # "section.key" or "helium_purity" -> Dist
    initial: dict
    setpoints: list
    wind: dict  # key -> Dist
    reference_height: float
    gusts: tuple[Template, ...] = ()
    steps: tuple[Template, ...] = ()
    faults: tuple[Template, ...] = ()
    success: dict = field(default_factory=dict)
    overrides: tuple[str, ...] = ()  # the command line's --seed / --vehicle, to re-run with

    def rerun_command(self, out: Path, index: int) -> str:
        """The command that flies run ``index`` of this campaign again, alone."""
        return " ".join(
            ["lta campaign", str(self.path), *self.overrides, f"--only {index} --out {out}"]
        )

    @property
    def last_setpoint_time(self) -> float:
        return max((float(s["time"]) for s in self.setpoints), default=0.0)

    def identity(self) -> str:
        """Hash of everything that decides the rows (not the number of runs)."""
        d = copy.deepcopy(self.data)
        d.get("campaign", {}).pop("runs", None)
        d["campaign"] = {**d.get("campaign", {}), "seed": self.seed}
        d["_vehicle"] = self.vehicle_data
        text = json.dumps(d, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()


SECTIONS = {
    "campaign": {"name", "seed", "runs", "duration", "control_rate", "sensor_noise"},
    "vehicle": {"file", "perturb"},
    "initial": {"altitude", "pitch", "roll"},
    "setpoints": None,
    "wind": {*WIND_KEYS, "reference_height", "gusts", "steps"},
    "faults": None,
    "success": set(SUCCESS_DEFAULTS),
}
NUMERIC_KINDS = {"pos", "nonneg", "real"}


def _template(where: str, t, required: tuple[str, ...]) -> Template:
    if not isinstance(t, dict):
        raise CampaignError(f"{where}: expected a table")
    p = t.get("probability", 1.0)
    if not _is_number(p) or not 0.0 <= p <= 1.0:
        raise CampaignError(f"{where}: probability: expected a number in [0, 1], got {p!r}")
    for k in required:
        if k not in t:
            raise CampaignError(f"{where}: missing key {k!r}")
    keys = {}
    for k, v in t.items():
        if k == "probability":
            continue
        keys[k] = parse_dist(f"{where} {k}", v) if isinstance(v, dict) and "dist" in v else v
    return Template(where, float(p), keys)


def _derived_dist(where: str, key: str, spec: dict, nominal) -> Dist:
    """``{ dist = "derived" }`` of an estimated number: uniform over the plausible range
    ``lta sensitivity`` gives for the nominal vehicle (the Munk moment of the equivalent
    ellipsoid for Cm_alpha / Cn_beta, ring-wing data for CY_beta and cp_dx, the declared
    bracket of the tethers' axial damping ratio; :func:`tools.design.sensitivity.
    derived_ranges`). Uniform: the range is a pair of bounds, with no value inside it more
    likely than another."""
    from tools.design.sensitivity import SECTIONS, derived_ranges

    sec, _, k = key.partition(".")
    if SECTIONS.get(k) != sec:
        raise CampaignError(
            f'{where}: dist = "derived": only for '
            + ", ".join(f"{s}.{p}" for p, s in SECTIONS.items())
        )
    extra = sorted(set(spec) - {"dist"})
    if extra:
        raise CampaignError(f'{where}: dist = "derived" takes no other key, got {extra[0]!r}')
    r = derived_ranges(nominal)[k]
    return Dist(where, "uniform", {"low": r.low, "high": r.high})


def parse_campaign(data: dict, path: str = "<dict>") -> Campaign:
    """Validate a parsed campaign dictionary; raises :class:`CampaignError`."""
    from plant_sim.vehicle import load_vehicle

    unknown = sorted(set(data) - set(SECTIONS))
    if unknown:
        raise CampaignError(f"{path}: unknown section [{unknown[0]}]; expected {sorted(SECTIONS)}")
    for sec, keys in SECTIONS.items():
        if keys is None or sec not in data:
            continue
        if not isinstance(data[sec], dict):
            raise CampaignError(f"{path}: [{sec}]: expected a table")
        bad = sorted(set(data[sec]) - keys)
        if bad:
            raise CampaignError(f"{path}: [{sec}]: unknown key {bad[0]!r}; expected {sorted(keys)}")
    c = data.get("campaign", {})
    seed = c.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise CampaignError(f"{path}: [campaign] seed: expected an integer >= 0, got {seed!r}")
    runs = c.get("runs", 100)
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise CampaignError(f"{path}: [campaign] runs: expected an integer >= 1, got {runs!r}")
    duration = c.get("duration", 120.0)
    if not _is_number(duration) or duration <= 0:
        raise CampaignError(f"{path}: [campaign] duration: expected a number > 0 (s)")
    rate = c.get("control_rate", 100.0)
    if not _is_number(rate) or rate <= 0:
        raise CampaignError(f"{path}: [campaign] control_rate: expected a number > 0 (Hz)")
    noise = c.get("sensor_noise", True)
    if not isinstance(noise, bool):
        raise CampaignError(f"{path}: [campaign] sensor_noise: expected true or false")
    veh = data.get("vehicle", {})
    vfile = veh.get("file", "")
    if not isinstance(vfile, str):
        raise CampaignError(f"{path}: [vehicle] file: expected a path string")
    if vfile:
        vp = Path(vfile)
        if not vp.is_absolute():
            vp = Path(path).parent / vp
        vfile = os.path.normpath(vp)  # --vehicle's is relative to the file: "../../x" folded
    nominal = load_vehicle(vfile or None)
    perturb = {}
    pt = veh.get("perturb", {})
    if not isinstance(pt, dict):
        raise CampaignError(f"{path}: [vehicle.perturb]: expected a table")
    for key, spec in pt.items():
        where = f"{path}: [vehicle.perturb] {key}"
        if key == "helium_purity":
            if "body.gas_density" in pt:
                raise CampaignError(f"{where}: and body.gas_density both set the gas density")
        else:
            sec, _, k = key.partition(".")
            if SCHEMA.get(sec, {}).get(k) not in NUMERIC_KINDS or not sec:
                raise CampaignError(
                    f"{where}: expected 'section.key' of a number of the vehicle file "
                    "(e.g. body.mass, aero.CL_alpha, tethers.youngs_modulus, "
                    "winch.time_constant) or helium_purity"
                )
        if isinstance(spec, dict) and spec.get("dist") == "derived":
            perturb[key] = _derived_dist(where, key, spec, nominal)
            continue
        perturb[key] = parse_dist(where, spec, relative_ok=True)
    ini = data.get("initial", {})
    for k, v in ini.items():
        if not _is_number(v):
            raise CampaignError(f"{path}: [initial] {k}: expected a finite number")
    sps = data.get("setpoints", [])
    if not isinstance(sps, list) or not all(isinstance(s, dict) and "time" in s for s in sps):
        raise CampaignError(f"{path}: [[setpoints]]: expected tables with a time")
    w = data.get("wind", {})
    wind = {}
    for k in WIND_KEYS:
        d = parse_dist(f"{path}: [wind] {k}", w.get(k, WIND_DEFAULTS[k]))
        if k == "mean_speed" and d.random and d.kind != "choice":
            lo = DEFAULT_WIND_RANGE[0] if d.lo is None else d.lo
            hi = DEFAULT_WIND_RANGE[1] if d.hi is None else d.hi
            d = Dist(d.where, d.kind, d.params, lo, hi)
        wind[k] = d
    ref_h = w.get("reference_height", ini.get("altitude", 150.0))
    if not _is_number(ref_h) or ref_h <= 0:
        raise CampaignError(f"{path}: [wind] reference_height: expected a number > 0 (m)")

    def templates(items, where, required):
        if not isinstance(items, list):
            raise CampaignError(f"{path}: {where}: expected an array of tables")
        return tuple(
            _template(f"{path}: {where} #{n + 1}", t, required) for n, t in enumerate(items)
        )

    gusts = templates(w.get("gusts", []), "[[wind.gusts]]", ("start", "duration", "amplitude"))
    steps = templates(w.get("steps", []), "[[wind.steps]]", ("time", "delta"))
    faults = templates(data.get("faults", []), "[[faults]]", ("kind", "start"))
    for f in faults:
        if not isinstance(f.keys["kind"], str):
            raise CampaignError(f"{f.where}: kind: expected a string")
    s = {**SUCCESS_DEFAULTS, **data.get("success", {})}
    for k, v in s.items():
        if k == "allow_slack":
            if not isinstance(v, bool):
                raise CampaignError(f"{path}: [success] allow_slack: expected true or false")
        elif not (isinstance(v, int | float) and not isinstance(v, bool)) or v < 0 or v != v:
            raise CampaignError(f"{path}: [success] {k}: expected a number >= 0, got {v!r}")
    last_sp = max((float(x["time"]) for x in sps), default=0.0)
    if last_sp + s["evaluate_after"] >= duration:
        raise CampaignError(
            f"{path}: [success] evaluate_after: the last set-point ({last_sp:g} s) plus "
            f"{s['evaluate_after']:g} s leaves nothing of the {duration:g} s run to evaluate"
        )
    return Campaign(
        path=path,
        data=data,
        name=str(c.get("name", Path(path).stem)),
        seed=seed,
        runs=runs,
        duration=float(duration),
        control_rate=float(rate),
        sensor_noise=noise,
        vehicle_file=vfile or None,
        vehicle_data=nominal.data,
        perturb=perturb,
        initial=dict(ini),
        setpoints=[dict(x) for x in sps],
        wind=wind,
        reference_height=float(ref_h),
        gusts=gusts,
        steps=steps,
        faults=faults,
        success=s,
    )


def load_campaign(
    path: str | Path, seed: int | None = None, vehicle: str | Path | None = None
) -> Campaign:
    """Read and validate a campaign file (``seed`` overrides ``[campaign] seed``, ``vehicle``
    the nominal vehicle file of ``[vehicle] file``, relative to the working directory)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise CampaignError(f"{path}: cannot read campaign file ({exc.strerror})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise CampaignError(f"{path}: not a valid TOML file ({exc})") from None
    overrides = []
    if seed is not None:
        data.setdefault("campaign", {})["seed"] = seed
        overrides.append(f"--seed {seed}")
    if vehicle is not None:
        if not Path(vehicle).is_file():
            raise CampaignError(f"--vehicle: {vehicle}: no such vehicle file (expected a .toml)")
        # relative to the campaign file, as [vehicle] file is read: the identity (which
        # holds it) is then the same in any checkout, and a stored campaign re-runs there
        rel = os.path.relpath(Path(vehicle).resolve(), Path(path).resolve().parent)
        data.setdefault("vehicle", {})["file"] = Path(rel).as_posix()
        overrides.append(f"--vehicle {vehicle}")
    return replace(parse_campaign(data, str(path)), overrides=tuple(overrides))


# ------------------------------------------------------------------------ sampling


@dataclass
class RunInputs:
    """What run ``index`` draws: its scenario dictionary, its vehicle and the columns."""

    index: int
    seed: int
    scenario: dict  # parse_scenario's input, without [vehicle] file
    vehicle: dict  # the perturbed vehicle file's data
    columns: dict  # sampled inputs for the table


def _fmt_events(items: list[dict], time_key: str, what: str) -> str:
    out = []
    for it in items:
        dur = f"+{it['duration']:.3g}s" if _is_number(it.get("duration")) else ""
        t = it.get(time_key)
        at = f"@{t:.4g}s" if _is_number(t) else ""
        out.append(f"{it.get(what, '')}{at}{dur}")
    return ";".join(out)


def sample_run(campaign: Campaign, index: int) -> RunInputs:
    """The inputs of run ``index``: deterministic in (campaign seed, index)."""
    rng = np.random.default_rng([campaign.seed, index])
    seed = int(rng.integers(0, 2**31 - 1))
    wind = {k: float(campaign.wind[k].draw(rng)) for k in WIND_KEYS}
    gusts = [g for t in campaign.gusts if (g := t.draw(rng)) is not None]
    steps = [s for t in campaign.steps if (s := t.draw(rng)) is not None]
    faults = [f for t in campaign.faults if (f := t.draw(rng)) is not None]
    veh = copy.deepcopy(campaign.vehicle_data)
    pcols = {}
    for key, dist in campaign.perturb.items():
        if key == "helium_purity":
            purity = float(min(max(dist.draw(rng, 1.0), 0.0), 1.0))
            rho_gas = campaign.vehicle_data["body"]["gas_density"]
            rho_air = veh["atmosphere"]["rho0"]
            veh["body"]["gas_density"] = purity * rho_gas + (1.0 - purity) * rho_air
            pcols["vehicle.helium_purity"] = purity
            continue
        sec, _, k = key.partition(".")
        nominal = campaign.vehicle_data[sec][k]
        v = float(dist.draw(rng, nominal))
        kind = SCHEMA[sec][k]
        if kind == "pos":
            v = max(v, 1e-9 * abs(nominal) if nominal else 1e-12)
        elif kind == "nonneg":
            v = max(v, 0.0)
        if key == "body.gas_density":
            v = min(v, 0.999 * veh["atmosphere"]["rho0"])
        if key == "aero.alpha_stall":
            v = min(v, 89.0)
        veh[sec][k] = v
        pcols[f"vehicle.{key}"] = v
    scenario = {
        "run": {
            "duration": campaign.duration,
            "seed": seed,
            "control_rate": campaign.control_rate,
        },
        "initial": dict(campaign.initial),
        "wind": {
            **wind,
            "reference_height": campaign.reference_height,
            "gusts": gusts,
            "steps": steps,
        },
        "sensors": {"noise": campaign.sensor_noise},
        "setpoints": [dict(s) for s in campaign.setpoints],
    }
    if faults:
        scenario["faults"] = faults
    columns = {
        "index": index,
        "seed": seed,
        "wind_mps": wind["mean_speed"],
        "turbulence_scale": wind["turbulence_scale"],
        "shear_exponent": wind["shear_exponent"],
        "wind_from_deg": wind["from_direction"],
        "gust_peak_mps": max((abs(g["amplitude"]) for g in gusts), default=0.0),
        "gusts": _fmt_events([{**g, "a": f"{g['amplitude']:.3g}m/s"} for g in gusts], "start", "a"),
        "steps": _fmt_events([{**s, "d": f"{s['delta']:+.3g}m/s"} for s in steps], "time", "d"),
        "faults": _fmt_events(faults, "start", "kind"),
        **pcols,
    }
    return RunInputs(index, seed, scenario, veh, columns)


def input_columns(campaign: Campaign) -> list[str]:
    return list(sample_run(campaign, 0).columns)


METRIC_COLUMNS = [
    "status",
    "reason",
    "settling_time_s",
    "altitude_excursion_m",
    "tension_max_N",
    "tension_min_N",
    "tension_margin_N",
    "tension_margin_frac",
    "winch_duty",
    "peak_winch_speed_mps",
    "slack",
    "error",
]
WALL_COLUMN = "wall_seconds"  # not deterministic: excluded from comparisons


def table_columns(campaign: Campaign) -> list[str]:
    return [*input_columns(campaign), *METRIC_COLUMNS, WALL_COLUMN]


# ------------------------------------------------------------------------ one run


def vehicle_toml(data: dict, header: str = "") -> str:
    """The text of a vehicle file (the schema's flat sections) for ``data``."""

    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(float(v))

    lines = [f"# {h}" for h in header.splitlines()]
    lines += [f"{k} = {val(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for sec, block in data.items():
        if isinstance(block, dict):
            lines += ["", f"[{sec}]", *(f"{k} = {val(v)}" for k, v in block.items())]
    return "\n".join(lines) + "\n"


def _targets(t: np.ndarray, initial_alt: float, setpoints: list) -> np.ndarray:
    tgt = np.full_like(t, initial_alt)
    for sp in sorted(setpoints, key=lambda s: s["time"]):
        if "altitude" in sp:
            tgt[t >= sp["time"]] = sp["altitude"]
    return tgt


def campaign_metrics(truth: dict, scenario, vehicle, success: dict) -> dict:
    """The row's metrics from a run's truth log (see ``tools/experiments/campaigns/example.toml``):

    - settling_time_s: the worst (altitude, pitch) settling time, within
      ``settling_band`` of the step, of the last set-point that steps each (s; inf when it
      does not settle by the end; nan without a step);
    - altitude_excursion_m: max |altitude - operator target| from the last set-point plus
      ``evaluate_after`` to the end (m);
    - tension_max_N / tension_min_N over all tethers and the whole run; tension_margin_N =
      working load - max; tension_margin_frac = that / working load;
    - winch_duty: mean over the run and the three winches of |commanded line speed| /
      speed limit; peak_winch_speed_mps; slack: a tension below 1 N.
    """
    from tools.design.control_design import step_metrics

    t = truth["t_s"]
    alt, pitch = -truth["z"], truth["theta"]
    tensions = np.stack([truth[k] for k in truth if k.startswith("tension_")], axis=1)
    cmds = np.stack([truth["ucmd_fore"], truth["ucmd_aft_stbd"], truth["ucmd_aft_port"]], axis=1)
    wl = float(vehicle.get("tethers", "working_load"))
    vmax = float(vehicle.get("winch", "speed_limit"))
    settle = []
    prev = {"altitude": scenario.altitude, "pitch": scenario.pitch}
    last = {}
    for sp in scenario.setpoints:
        for name, target in (("altitude", sp.altitude), ("pitch", sp.pitch)):
            if abs(target - prev[name]) > 1e-9:
                last[name] = (sp.time, target, prev[name])
            prev[name] = target
    for name, y in (("altitude", alt), ("pitch", pitch)):
        if name in last:
            t_sp, target, start = last[name]
            win = t >= t_sp
            m = step_metrics(t[win] - t_sp, y[win], target, start, band=success["settling_band"])
            settle.append(m["settling_time"])
    settling = max(settle) if settle else math.nan
    t_eval = max((s.time for s in scenario.setpoints), default=0.0) + success["evaluate_after"]
    ev = t >= t_eval
    tgt = _targets(t, scenario.altitude, [{"time": s.time, "altitude": s.altitude}
                                          for s in scenario.setpoints])  # fmt: skip
    excursion = float(np.max(np.abs(alt[ev] - tgt[ev])))
    tmax, tmin = float(tensions.max()), float(tensions.min())
    slack = bool(tmin < UNLOADED_TENSION_N)
    margin = wl - tmax
    out = {
        "settling_time_s": float(settling),
        "altitude_excursion_m": excursion,
        "tension_max_N": tmax,
        "tension_min_N": tmin,
        "tension_margin_N": float(margin),
        "tension_margin_frac": float(margin / wl),
        "winch_duty": float(np.mean(np.abs(cmds)) / vmax),
        "peak_winch_speed_mps": float(np.max(np.abs(cmds))),
        "slack": slack,
    }
    reasons = []
    if slack and not success["allow_slack"]:
        reasons.append(f"slack tether (min tension {tmin:.0f} N)")
    limit = success["max_tension_fraction"] * wl
    if tmax > limit:
        reasons.append(f"tension {tmax:.0f} N > {limit:.0f} N")
    if not excursion <= success["altitude_band"]:
        reasons.append(f"altitude excursion {excursion:.2f} m > {success['altitude_band']:g} m")
    if not (math.isnan(settling) or settling <= success["max_settling_time"]):
        reasons.append(f"settling {settling:.1f} s > {success['max_settling_time']:g} s")
    out["status"] = "failed" if reasons else "ok"
    out["reason"] = "; ".join(reasons)
    return out


def run_one(
    campaign: Campaign, index: int, gains: dict[str, float], keep_dir: str | None = None
) -> dict:
    """Fly run ``index``; returns ``{"row": ..., "vehicle_toml": ...}``.

    Never raises for a run that fails: an exception becomes a row with status ``error``
    and the exception's text. With ``keep_dir`` the run's files (``truth.csv``,
    ``firmware_log.csv``, ``scenario.toml``-like JSON, ``vehicle.toml``) stay there.
    """
    from plant_sim.scenario import parse_scenario
    from plant_sim.trim import trim_for_scenario
    from plant_sim.vehicle import load_vehicle
    from tools.design.schedule_builder import rig_params
    from tools.experiments.run_metrics import read_truth
    from tools.rig.closed_loop import run_in_process

    t0 = time.perf_counter()
    inputs = sample_run(campaign, index)
    row = {**inputs.columns, **{k: "" for k in METRIC_COLUMNS}}
    text = vehicle_toml(
        inputs.vehicle,
        f"run {index} of campaign {campaign.name!r} (seed {campaign.seed}): the true vehicle,\n"
        f"perturbed from {campaign.vehicle_file or 'the default vehicle (bat35)'}",
    )
    tmp = None
    try:
        if keep_dir is None:
            tmp = tempfile.TemporaryDirectory(prefix="lta-campaign-")
            run_dir = Path(tmp.name)
        else:
            # absolute: the scenario resolves its vehicle file against its own folder, so a
            # relative --out (as the report's re-run commands print it) would be doubled
            run_dir = Path(keep_dir).resolve()
            run_dir.mkdir(parents=True, exist_ok=True)
        vpath = run_dir / "vehicle.toml"
        vpath.write_text(text)
        sc_data = {**inputs.scenario, "vehicle": {"file": str(vpath)}}
        (run_dir / "scenario.json").write_text(json.dumps(sc_data, indent=2))
        scenario = parse_scenario(sc_data, str(run_dir / "scenario.json"))
        vehicle = load_vehicle(vpath)
        tr = trim_for_scenario(vehicle, scenario)
        rig = rig_params(vehicle, tr, sensor_noise=scenario.sensor_noise)
        params = {**gains, **rig}
        r = run_in_process(scenario, params, run_dir)
        if keep_dir is not None:
            (run_dir / "firmware_status.json").write_text(json.dumps(r["firmware"], indent=2))
        truth = read_truth(run_dir / "truth.csv")
        row.update(campaign_metrics(truth, scenario, vehicle, campaign.success))
    except Exception as exc:  # noqa: BLE001 - a run that raises is a row, the campaign goes on
        log.debug("run %d raised:\n%s", index, traceback.format_exc())
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}".replace("\n", " ").replace("\r", " ")
    finally:
        if tmp is not None:
            tmp.cleanup()
    row[WALL_COLUMN] = time.perf_counter() - t0
    return {"row": row, "vehicle_toml": text}


def warm_up(gains: dict[str, float]) -> float:
    """Load the compiled plant on this process (numba's cache) with a 0.1 s closed loop."""
    from plant_sim.scenario import parse_scenario
    from plant_sim.trim import trim
    from plant_sim.vehicle import load_vehicle
    from tools.design.schedule_builder import rig_params
    from tools.rig.closed_loop import run_in_process

    t0 = time.perf_counter()
    sc = parse_scenario({"run": {"duration": 0.1}, "sensors": {"noise": False}})
    v = load_vehicle()
    tr = trim(v, 8.0, sc.altitude, sc.pitch)
    run_in_process(sc, {**gains, **rig_params(v, tr)}, None)
    return time.perf_counter() - t0


# ------------------------------------------------------------------------ the table


def format_cell(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def read_rows(path: Path, columns: list[str]) -> dict[int, list[str]]:
    """Finished rows of a table by index (a torn last line, a duplicate: dropped)."""
    rows: dict[int, list[str]] = {}
    if not path.exists():
        return rows
    with path.open(newline="") as f:
        reader = csv.reader(f)
        head = next(reader, None)
        if head is None:
            return rows
        if head != columns:
            raise CampaignError(
                f"{path}: its columns are not this campaign's (another campaign, or a "
                "different version of lta): use another --out"
            )
        for r in reader:
            if len(r) != len(columns) or not r[0].isdigit() or not r[-1]:
                continue
            try:
                float(r[-1])
            except ValueError:
                continue
            rows.setdefault(int(r[0]), r)
    return rows


def write_rows(path: Path, columns: list[str], rows: dict[int, list[str]]) -> None:
    """The whole table, sorted by index, replacing ``path`` atomically."""
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        for i in sorted(rows):
            w.writerow(rows[i])
    os.replace(tmp, path)


def load_table(out: Path) -> tuple[list[str], list[dict]]:
    """The rows of ``OUT/runs.csv`` as dicts (strings), sorted by index."""
    with (Path(out) / RUNS_CSV).open(newline="") as f:
        reader = csv.DictReader(f)
        rows = [r for r in reader if r.get(WALL_COLUMN)]
        return list(reader.fieldnames or []), sorted(rows, key=lambda r: int(r["index"]))


# ------------------------------------------------------------------------ the campaign


def prepare_out(campaign: Campaign, out: Path, gains: str | None = None) -> dict[str, float]:
    """Check (or record) the output directory's campaign; the gain schedule (designed
    once for the nominal vehicle and cached as ``OUT/gains.parm``)."""
    from firmware.parameters import read_layers, read_parm, write_parm
    from plant_sim.vehicle import parse_vehicle as _pv
    from tools.design.schedule_builder import build_schedule, schedule_params

    out.mkdir(parents=True, exist_ok=True)
    ident = {"name": campaign.name, "seed": campaign.seed, "identity": campaign.identity()}
    ipath = out / IDENTITY
    if ipath.exists():
        old = json.loads(ipath.read_text())
        if old.get("identity") != ident["identity"]:
            raise CampaignError(
                f"{out} holds another campaign ({old.get('name')!r}, seed {old.get('seed')}) "
                "or this campaign file has changed: use another --out"
            )
    else:
        ipath.write_text(json.dumps({**ident, "file": campaign.path}, indent=2) + "\n")
        if Path(campaign.path).is_file():
            (out / "campaign.toml").write_text(Path(campaign.path).read_text())
    gpath = out / GAINS
    files = [gains] if isinstance(gains, str | Path) else list(gains or [])
    if files:
        # the --params files layered; each run adds the rig calibration of its vehicle
        given = read_layers(files, need_rig=False)
        if gpath.exists() and read_parm(gpath) != given:
            raise CampaignError(
                f"{gpath}: differs from --params {' '.join(map(str, files))}: use another --out"
            )
        if not gpath.exists():
            write_parm(gpath, given, f"--params {' '.join(map(str, files))}, layered")
    if not gpath.exists():
        designs = build_schedule(_pv(campaign.vehicle_data, "nominal"))
        write_parm(
            gpath,
            schedule_params(designs),
            f"gain schedule of campaign {campaign.name!r}, designed for the nominal vehicle",
        )
    return read_parm(gpath)


def _open_client(workers: int | None, scheduler: str | None):
    from dask.distributed import Client, LocalCluster

    quiet = max(logging.WARNING, logging.getLogger().getEffectiveLevel())
    for name in ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.core"):
        logging.getLogger(name).setLevel(quiet)
    if scheduler:
        return Client(scheduler), None
    cluster = LocalCluster(
        n_workers=workers or os.cpu_count() or 1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",  # the scheduler, the nannies and the workers: loopback only
        dashboard_address="127.0.0.1:0",  # its HTTP server too (a free port)
        silence_logs=quiet,
    )
    return Client(cluster), cluster


def run_campaign(
    campaign: Campaign,
    out: Path,
    *,
    runs: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    gains: str | None = None,
    progress=print,
    report: bool = True,
    client=None,
) -> dict:
    """Run (or resume) the campaign into ``out``; returns a summary.

    Parameters
    ----------
    runs : int, optional
        Number of runs (default the file's ``[campaign] runs``); finished runs in
        ``OUT/runs.csv`` are not run again.
    workers : int, optional
        Worker processes of the LocalCluster (default: the CPU count).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:8786``) instead.
    client : dask.distributed.Client, optional
        An open client to use (and not close).
    """
    out = Path(out)
    n = campaign.runs if runs is None else runs
    gvals = prepare_out(campaign, out, gains)
    columns = table_columns(campaign)
    path = out / RUNS_CSV
    rows = read_rows(path, columns)
    write_rows(path, columns, rows)  # a clean file (a torn last line dropped) to append to
    todo = [i for i in range(n) if i not in rows]
    skipped = n - len(todo)
    summary = {"runs": n, "resumed_from": skipped, "ran": 0, "wall_seconds": 0.0}
    if skipped:
        progress(f"  resuming: {skipped} of {n} runs already in {path}")
    (out / "vehicles").mkdir(exist_ok=True)
    t0 = time.perf_counter()
    if todo:
        summary.update(_run_many(campaign, out, todo, gvals, columns, rows, n, skipped,
                                 workers, scheduler, client, progress))  # fmt: skip
    summary["wall_seconds"] = time.perf_counter() - t0
    write_rows(path, columns, rows)  # sorted by index: the same table however it ran
    if report:
        from tools.experiments.campaign_report import write_report  # (plots: matplotlib, late)

        summary["report"] = write_report(campaign, out, n, load_table(out)[1])
    return summary


def _run_many(campaign, out, todo, gvals, columns, rows, n, skipped, workers, scheduler,
              client, progress) -> dict:  # fmt: skip
    from dask.distributed import as_completed

    own = client is None
    cluster = None
    t_start = time.perf_counter()
    if own:
        client, cluster = _open_client(workers, scheduler)
    try:
        n_workers = len(client.scheduler_info(n_workers=-1)["workers"])
        where = scheduler or (cluster and "LocalCluster on 127.0.0.1") or "the given client"
        progress(f"  {len(todo)} runs on {n_workers} Dask workers ({where})")
        t_warm = time.perf_counter()
        client.run(warm_up, gvals)
        startup = time.perf_counter() - t_start
        warm = time.perf_counter() - t_warm
        camp_f, gains_f = client.scatter([campaign, gvals], broadcast=True)
        t0 = time.perf_counter()
        token = uuid.uuid4().hex[:8]
        futures = {}
        for i in todo:
            key = f"lta-run-{campaign.seed}-{i}-{token}"
            futures[client.submit(run_one, camp_f, i, gains_f, key=key, pure=False)] = i
        done = skipped
        counts = {"ok": 0, "failed": 0, "error": 0}
        sim = 0.0
        with (out / RUNS_CSV).open("a", newline="") as f:
            writer = csv.writer(f, lineterminator="\n")
            try:
                for fut in as_completed(futures):
                    i = futures[fut]
                    try:
                        res = fut.result()
                    except Exception as exc:  # noqa: BLE001 - a lost worker: an error row
                        inputs = sample_run(campaign, i)
                        row = {**inputs.columns, **{k: "" for k in METRIC_COLUMNS}}
                        row.update(status="error", error=f"{type(exc).__name__}: {exc}")
                        row[WALL_COLUMN] = 0.0
                        res = {"row": row, "vehicle_toml": ""}
                    row = res["row"]
                    cells = [format_cell(row[c]) for c in columns]
                    writer.writerow(cells)
                    f.flush()
                    rows[i] = cells
                    if res["vehicle_toml"]:
                        (out / "vehicles" / f"run_{i:05d}.toml").write_text(res["vehicle_toml"])
                    done += 1
                    counts[row["status"]] += 1
                    if row["status"] != "error":
                        sim += campaign.duration
                    el = time.perf_counter() - t0
                    rate = (done - skipped) / el if el > 0 else 0.0
                    eta = (n - done) / rate if rate > 0 else math.inf
                    msg = row["reason"] or row["error"]
                    progress(
                        f"  [{done:>{len(str(n))}}/{n}] run {i:05d} {row['status']:<6} "
                        f"wind {row['wind_mps']:5.1f} m/s  {row[WALL_COLUMN]:5.1f} s  "
                        f"({rate:.2f} runs/s, ETA {eta:.0f} s){'  ' + msg if msg else ''}"
                    )
            except KeyboardInterrupt:
                client.cancel(list(futures))
                progress(
                    f"  interrupted: {done} of {n} runs in {out / RUNS_CSV}; the same command "
                    "resumes"
                )
                raise
        wall = time.perf_counter() - t0
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
    return {
        "ran": len(todo),
        "workers": n_workers,
        "startup_seconds": startup,
        "warm_up_seconds": warm,
        "run_wall_seconds": wall,
        "runs_per_second": len(todo) / wall if wall > 0 else math.inf,
        "sim_seconds": sim,
        "counts": counts,
    }


def run_only(campaign: Campaign, out: Path, index: int, gains: str | None = None) -> dict:
    """Re-run run ``index`` alone, in this process, keeping its files in
    ``OUT/run_NNNNN/`` (and a plot); compares its row with the campaign's, if there."""
    from tools.experiments.run_metrics import plot_run, read_truth

    out = Path(out)
    gvals = prepare_out(campaign, out, gains)
    columns = table_columns(campaign)
    run_dir = out / f"run_{index:05d}"
    res = run_one(campaign, index, gvals, keep_dir=str(run_dir))
    row = res["row"]
    cells = [format_cell(row[c]) for c in columns]
    with (run_dir / "row.csv").open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        w.writerow(cells)
    if (run_dir / "truth.csv").exists() and row["status"] != "error":
        from plant_sim.scenario import parse_scenario

        sc = parse_scenario(json.loads((run_dir / "scenario.json").read_text()))
        plot_run(
            read_truth(run_dir / "truth.csv"),
            run_dir / "firmware_log.csv",
            sc,
            run_dir / "run.png",
            f"campaign {campaign.name!r} run {index} (wind {row['wind_mps']:.1f} m/s)",
        )
    same = None
    camp = read_rows(out / RUNS_CSV, columns).get(index)
    if camp is not None:
        same = [c for c, a, b in zip(columns, cells, camp, strict=True)
                if c != WALL_COLUMN and a != b]  # fmt: skip
    return {"row": row, "cells": cells, "dir": run_dir, "differs": same}


# ------------------------------------------------------------------------ CLI


def _handler(args) -> int:
    campaign = load_campaign(args.file, seed=args.seed, vehicle=args.vehicle)
    out = Path(args.out)
    if args.only is not None:
        print(f"lta campaign: run {args.only} of {args.file} alone -> {out}")
        r = run_only(campaign, out, args.only, gains=args.params)
        row = r["row"]
        for c in table_columns(campaign):
            print(f"  {c:<28} {format_cell(row[c])}")
        print(f"  files in {r['dir']}")
        if r["differs"] is None:
            print(f"  (no row {args.only} in {out / RUNS_CSV} to compare with)")
        elif not r["differs"]:
            print(f"  identical to the campaign's row {args.only} (wall time aside)")
        else:
            print(f"  DIFFERS from the campaign's row {args.only} in: {', '.join(r['differs'])}")
            return 1
        return 0
    runs = args.runs or campaign.runs
    print(
        f"lta campaign: {args.file} ({campaign.name}, seed {campaign.seed}), {runs} runs -> {out}"
    )
    s = run_campaign(
        campaign,
        out,
        runs=runs,
        workers=args.workers,
        scheduler=args.scheduler,
        gains=args.params,
    )
    rep = s["report"]
    print(
        f"  success {rep['ok']} of {rep['runs']} ({100 * rep['success_rate']:.1f} %), "
        f"failed {rep['failed']}, errors {rep['error']}"
    )
    if s.get("ran"):
        print(
            f"  {s['ran']} runs in {s['run_wall_seconds']:.1f} s on {s['workers']} workers: "
            f"{s['runs_per_second']:.2f} runs/s"
        )
    for f in (RUNS_CSV, "report.md", "report.json", *rep["plots"]):
        print(f"  wrote {out / f}")
    return 0


def add_parser(subparsers):
    p = subparsers.add_parser(
        "campaign",
        help="Monte Carlo campaign of closed-loop runs on Dask (wind, faults, vehicle)",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("file", help="campaign TOML (see tools/experiments/campaigns/example.toml)")
    p.add_argument(
        "--runs", type=positive_int, default=None, help="number of runs (default: file's)"
    )
    p.add_argument(
        "--workers", type=positive_int, default=None, help="LocalCluster processes (default: cores)"
    )
    p.add_argument("--scheduler", default=None, help="an existing Dask scheduler, tcp://HOST:8786")
    p.add_argument("--out", required=True, help="output directory (resumed if it exists)")
    p.add_argument("--only", type=nonnegative_int, default=None,
                   help="re-run run I alone, in this process, into OUT/run_IIIII/")  # fmt: skip
    p.add_argument("--seed", type=nonnegative_int, default=None, help="override [campaign] seed")
    p.add_argument("--vehicle", default=None,
                   help="nominal vehicle .toml (overrides [vehicle] file; the derived ranges "
                        "and the designed gains are this vehicle's)")  # fmt: skip
    p.add_argument(
        "--params",
        action="append",
        default=None,
        help=PARAMS_HELP + " (the rig's is made for each run; default: designed for the nominal)",
    )
    p.set_defaults(func=_handler)


__all__ = [
    "Campaign",
    "CampaignError",
    "Dist",
    "campaign_metrics",
    "load_campaign",
    "parse_campaign",
    "run_campaign",
    "run_one",
    "run_only",
    "sample_run",
]
