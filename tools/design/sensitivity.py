"""``lta sensitivity``: what stays trimmed, stable and within the paper's targets as each
estimated aerodynamic number of the vehicle, and the tethers' axial damping, moves over a
plausible range.

    lta sensitivity --out DIR [--vehicle FILE] [--params P ...] [--points N]
                    [--winds W ...] [--max-flights N] [--no-fly]

The four numbers are estimates in both vehicle files: the aerodynamic reference point
``cp_dx`` (m ahead of the CG), the pitch stiffness ``Cm_alpha`` (1/rad), the yaw stiffness
``Cn_beta`` (1/rad) and the side-force slope ``CY_beta`` (1/rad), all referred to the
file's A_throat and d_ref. Their ranges are derived from the vehicle's own geometry
(:func:`derived_ranges`):

* ``Cm_alpha``: the Munk moment of the equivalent prolate ellipsoid (same length and
  volume; Lamb's k-factors, :func:`plant_sim.added_mass.lamb_coefficients`; Munk, NACA
  Report 184, 1924; Tuckerman, NACA Report 210, 1926), M = q V (k2 - k1) sin 2 alpha, so
  Cm_alpha,Munk = 2 (k2 - k1) V / (A_throat d_ref) > 0 (destabilising). The file's value
  is read as that Munk term plus a stabilising fin / ring-lift term. The range runs from
  the bare hull (fin term 0: Cm_alpha = Cm_alpha,Munk) to a fin term twice the one the
  file implies (Cm_alpha = 2 Cm_alpha,file - Cm_alpha,Munk). The dynamics take the Munk
  moment inside the measured coefficients (plant_sim/dynamics.py, ground-relative added
  mass), which is why it belongs to this coefficient's range.
* ``Cn_beta``: the same for yaw (axisymmetric hull; positive Cn_beta weathervanes):
  from -Cm_alpha,Munk (bare hull) to 2 Cn_beta,file + Cm_alpha,Munk.
* ``CY_beta``: ring-wing lift of the shroud (an annular wing of chord l and outer diameter
  D, aspect ratio A = D / l, on its projected area D l), turned to sideslip: between the
  slender-body value (pi A / 2 on D l, i.e. 2 /rad on the outer frontal area: Munk's
  airship theory, R. T. Jones' low-aspect-ratio wing) and, by symmetry about it, twice
  Fletcher's measured value minus the slender-body one; Fletcher (NACA TN 4117, 1957)
  found the annular airfoil's lift slope twice that of a plane wing of the same aspect
  ratio, here Helmbold's 2 pi A / (2 + sqrt(A^2 + 4)). The file's value is always kept
  inside the range.
* ``cp_dx``: Fletcher also found the annular airfoil's aerodynamic centre where a plane
  wing's is, about a quarter chord from its leading edge; with the CG at mid-length (the
  rotor and generator in the throat, a symmetric shell) that is l/4 ahead of the CG
  (fins ineffective), and l/4 behind mirrors it (fins carrying the centre as far aft).

A fifth number is the tethers': the damping ratio of the lines' axial mode (``[tethers]
damping_ratio``, a Kelvin-Voigt term; 0.05 in both files, an estimate nobody has
measured). No geometry bounds it, so its range is declared (:data:`DAMPING_RANGE`): from 0,
a line with no material damping (the bound), to 0.5, the most the turbulence envelope was
flown with (damping added at the winch). The turbulence's slack is mostly that mode's; this
study asks the other question, whether the paper's test and the loop's stability depend on
it.

Each value is screened with the linear model, at every wind of the schedule: the trims at
the design point (150 m, 10 deg) and at the test's start (150 m, 5 deg) are searched
(:func:`plant_sim.trim.trim`); the perturbed plant is linearised at 10 deg and closed with
the *nominal* vehicle's schedule gains at that wind (the controller does not know the true
coefficient), continuous and discrete (100 Hz); and the paper's test (:class:`tools.
nonlinear_loop.StepScenario`) is run on that linear loop. The nonlinear check (the same
test on the nonlinear plant with the firmware's gain-scheduled controller, as ``lta
paper``) is flown only where the screen cannot answer: where the linear loop is stable
and its step response (worst 2 % settling, overshoot, recovery) moved from the nominal
vehicle's by more than :data:`SCREEN_TOLERANCE`; elsewhere the verdict is the nominal's
(marked as inferred). An unstable linear loop is not flown.

Writes ``sensitivity.md`` (the table, printed too), ``sensitivity.json`` and
``sensitivity.png``; progress lines go to stderr.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from plant_sim.added_mass import equivalent_spheroid, lamb_coefficients
from plant_sim.errors import PlantError, TrimError
from plant_sim.trim import trim
from plant_sim.vehicle import Vehicle, load_vehicle, parse_vehicle
from tools.cli_args import nonnegative_int, positive_float
from tools.design.control_design import (
    DesignError,
    augmented_discrete,
    discretise,
)
from tools.design.linearise import linearise
from tools.design.multi_model import loop_decay_continuous
from tools.design.nonlinear_check import StepScenario, closed_loop_linear, closed_loop_nonlinear
from tools.design.paper import DESIGN_ALTITUDE, DESIGN_PITCH, judge
from tools.design.schedule_builder import DEFAULT_WINDS, build_schedule
from tools.json_out import json_ready

#: The estimated aerodynamic coefficients this study moves, in [aero] of the vehicle file.
PARAMS = ("cp_dx", "Cm_alpha", "Cn_beta", "CY_beta")
#: The estimated tether numbers it moves, in [tethers]: the axial mode's damping ratio (the
#: turbulence envelope's slack is mostly that mode's, tools/experiments/results/turbulence/
#: envelope/README.md, "What the slack is made of").
LINE_PARAMS = ("damping_ratio",)
#: Every number the study can move, and the vehicle file's section of each.
SECTIONS = {**{k: "aero" for k in PARAMS}, **{k: "tethers" for k in LINE_PARAMS}}
#: The axial damping ratio's range: no material damping at all (the bound) to the most the
#: turbulence flights were flown with (damping added at the winch).
DAMPING_RANGE = (0.0, 0.5)
#: The envelope of the schedule, m/s.
ENVELOPE = (4.0, 25.0)
#: A linear step response counts as moved from the nominal's when its worst 2 % settling or
#: its worst recovery changed by more than this many seconds, or its worst overshoot by more
#: than this fraction of the step.
SCREEN_TOLERANCE = {"seconds": 5.0, "overshoot": 0.02}
START_PITCH = math.radians(5.0)  # rad, the paper test's start


class SensitivityError(PlantError):
    """A bad request to the sensitivity study (reported as one line, exit 2)."""


@dataclass(frozen=True)
class Range:
    """A plausible range of one coefficient, with how it was derived."""

    key: str
    low: float
    high: float
    nominal: float
    unit: str
    source: str

    def grid(self, points: int) -> list[float]:
        """``points`` values: the ends, the nominal, and points spread between them (the
        nominal always on the grid: the study's reference)."""
        if points < 3:
            raise SensitivityError(f"--points: expected at least 3, got {points}")
        n_lo = (points - 1) // 2
        if self.low >= self.nominal:  # the nominal at an end: every point on the other side
            n_lo = 0
        elif self.high <= self.nominal:
            n_lo = points - 1
        n_hi = points - 1 - n_lo
        lo = np.linspace(self.low, self.nominal, n_lo + 1)[:-1] if self.low < self.nominal else []
        hi = np.linspace(self.nominal, self.high, n_hi + 1)[1:] if self.high > self.nominal else []
        return [float(v) for v in (*lo, self.nominal, *hi)]


def ring_geometry(vehicle: Vehicle) -> dict:
    """Outer diameter D (m), chord l (m), aspect ratio D / l and the outer frontal area of
    the shroud read as an annular wing.

    The reference area A_throat is read as the true throat when it is smaller than the gas
    cross-section V / l (bat35: 12.6 m^2 against 28 m^2; the outer frontal area is then the
    throat plus the gas annulus), else as the outer frontal area itself (bat_paper, whose
    area ratio 0.2 puts the gas in a thin annulus inside its 140 m^2 reference disc).
    """
    b, a = vehicle.data["body"], vehicle.data["aero"]
    length, area = b["length"], a["throat_area"]
    gas = b["volume"] / length
    frontal = area + gas if area < gas else area
    diameter = math.sqrt(4.0 * frontal / math.pi)
    return {
        "diameter_m": diameter,
        "chord_m": length,
        "aspect_ratio": diameter / length,
        "frontal_area_m2": frontal,
        "reference_is": "throat" if area < gas else "outer frontal area",
    }


def munk_pitch_slope(vehicle: Vehicle) -> float:
    """Cm_alpha of the Munk moment of the equivalent prolate ellipsoid, 1/rad on
    q A_throat d_ref: 2 (k2 - k1) V / (A_throat d_ref) (Munk, NACA Report 184)."""
    b, a = vehicle.data["body"], vehicle.data["aero"]
    semi_a, semi_b = equivalent_spheroid(b["length"], b["volume"])
    k1, k2, _ = lamb_coefficients(semi_a, semi_b)
    return 2.0 * (k2 - k1) * b["volume"] / (a["throat_area"] * a["reference_length"])


def ring_lift_slopes(vehicle: Vehicle) -> tuple[float, float]:
    """(slender-body, Fletcher) lift slopes of the shroud as an annular wing, 1/rad on the
    vehicle's A_throat: pi A / 2 and 2 * 2 pi A / (2 + sqrt(A^2 + 4)) on D l."""
    g = ring_geometry(vehicle)
    ar = g["aspect_ratio"]
    projected = g["diameter_m"] * g["chord_m"]
    to_ref = projected / vehicle.data["aero"]["throat_area"]
    slender = math.pi * ar / 2.0
    fletcher = 2.0 * 2.0 * math.pi * ar / (2.0 + math.sqrt(ar * ar + 4.0))
    return slender * to_ref, fletcher * to_ref


def derived_ranges(vehicle: Vehicle) -> dict[str, Range]:
    """The plausible range of each of :data:`PARAMS` for this vehicle (see the module
    docstring for each derivation)."""
    a = vehicle.data["aero"]
    munk = munk_pitch_slope(vehicle)
    slender, fletcher = ring_lift_slopes(vehicle)
    length = vehicle.data["body"]["length"]
    cm, cn, cy, cp = a["Cm_alpha"], a["Cn_beta"], a["CY_beta"], a["cp_dx"]

    def span(*v):
        return min(v), max(v)

    out = {}
    lo, hi = span(munk, 2.0 * cm - munk, cm)
    out["Cm_alpha"] = Range(
        "Cm_alpha",
        lo,
        hi,
        cm,
        "1/rad",
        f"Munk moment of the equivalent prolate ellipsoid (Lamb k2 - k1; NACA Rep. 184): "
        f"{munk:+.3g} (bare hull) to fins twice the file's ({2 * cm - munk:+.3g})",
    )
    lo, hi = span(-munk, 2.0 * cn + munk, cn)
    out["Cn_beta"] = Range(
        "Cn_beta",
        lo,
        hi,
        cn,
        "1/rad",
        f"Munk yaw moment of the equivalent ellipsoid: {-munk:+.3g} (bare hull) to fins "
        f"twice the file's ({2 * cn + munk:+.3g})",
    )
    lo, hi = span(-slender, -(2.0 * fletcher - slender), cy)
    out["CY_beta"] = Range(
        "CY_beta",
        lo,
        hi,
        cy,
        "1/rad",
        f"ring-wing lift slope on A_throat: slender body {-slender:.3g}, Fletcher NACA TN "
        f"4117 {-fletcher:.3g}, symmetric about Fletcher {-(2 * fletcher - slender):.3g}",
    )
    lo, hi = span(-length / 4.0, length / 4.0, cp)
    out["cp_dx"] = Range(
        "cp_dx", lo, hi, cp, "m",
        f"ring-wing aerodynamic centre at c/4 (Fletcher NACA TN 4117), CG at mid-length: "
        f"+-{length / 4:.3g} m",
    )  # fmt: skip
    zeta = vehicle.data["tethers"]["damping_ratio"]
    lo, hi = span(*DAMPING_RANGE, zeta)
    out["damping_ratio"] = Range(
        "damping_ratio", lo, hi, zeta, "-",
        f"axial tether mode (Kelvin-Voigt): {lo:g} (no material damping, the bound) to {hi:g} "
        "(damping added at the winch, the most flown in turbulence); the file's value an "
        "unmeasured estimate",
    )  # fmt: skip
    return out


def perturbed(vehicle: Vehicle, key: str, value: float) -> Vehicle:
    """The vehicle with ``key`` of its section (:data:`SECTIONS`) set to ``value``
    (validated as a vehicle file)."""
    sec = SECTIONS[key]
    data = copy.deepcopy(vehicle.data)
    data[sec][key] = float(value)
    return parse_vehicle(data, f"{vehicle.source} with {sec}.{key} = {value:g}")


def nominal_schedule(vehicle: Vehicle, winds) -> dict[float, object]:
    """The existing schedule design (tools/design/schedule_builder.py, as ``lta paper``:
    altitude and
    pitch, 150 m, 10 deg) for the nominal vehicle, point by point: wind -> Design, or the
    one-line reason a point has no design (a DesignError or TrimError)."""
    out = {}
    for w in winds:
        try:
            out[w] = build_schedule(
                vehicle, [w], DESIGN_ALTITUDE, DESIGN_PITCH, outputs=("altitude", "pitch")
            )[0]
        except (DesignError, TrimError) as exc:
            out[w] = str(exc)
    return out


def loop_decay(lin, d) -> tuple[float, float]:
    """Slowest decay rates (1/s) of the continuous and the discrete loop of the linear plant
    ``lin`` closed with the gains of design ``d`` (negative: a growing mode)."""
    c = lin.C[lin.output_rows(d.output_names)]
    cont = loop_decay_continuous(lin, c, d.K, d.Kp, d.Ki)
    ad, bd = discretise(lin, d.dt)
    phi, _ = augmented_discrete(ad, bd, c, d.Kd, d.Kp, d.Ki, d.dt)
    disc = -float(np.log(np.max(np.abs(np.linalg.eigvals(phi))))) / d.dt
    return cont, disc


def _worst(m: dict) -> dict:
    rec = m["recovery"]
    return {
        "settling_s": float(m["settling_worst_s"]),
        "overshoot": float(m["overshoot_worst"]),
        "recovery_s": float(max(rec["altitude_s"], rec["pitch_s"])),
    }


def _moved(a: dict, b: dict) -> bool:
    """Whether two linear step summaries (:func:`_worst`) differ beyond the tolerance."""
    for k in ("settling_s", "recovery_s"):
        x, y = a[k], b[k]
        if math.isinf(x) != math.isinf(y):
            return True
        if math.isfinite(x) and abs(x - y) > SCREEN_TOLERANCE["seconds"]:
            return True
    return abs(a["overshoot"] - b["overshoot"]) > SCREEN_TOLERANCE["overshoot"]


def screen_point(vehicle: Vehicle, wind: float, d) -> dict:
    """The linear screen of one vehicle at one wind with the nominal design ``d``."""
    rec: dict = {"wind_mps": wind}
    try:
        tr10 = trim(vehicle, wind, DESIGN_ALTITUDE, DESIGN_PITCH)
        start = trim(vehicle, wind, DESIGN_ALTITUDE, START_PITCH)
    except TrimError as exc:
        rec.update(trim=False, why=str(exc))
        return rec
    rec["trim"] = True
    lin = linearise(tr10)
    cont, disc = loop_decay(lin, d)
    rec["decay_continuous"], rec["decay_discrete"] = cont, disc
    rec["decay"] = min(cont, disc)
    rec["stable"] = cont > 0 and disc > 0
    if rec["stable"]:
        true_design = replace(d, A=lin.A, B=lin.B, x0=lin.x0.copy())
        lin_run = closed_loop_linear(
            true_design, StepScenario(wind_speed=wind), start=start, vehicle=vehicle
        )
        rec["linear"] = _worst(lin_run["metrics"])
    rec["_start"] = start
    return rec


def fly(vehicle: Vehicle, wind: float, schedule: list, start) -> dict:
    """The paper's test on the nonlinear plant (as ``lta paper``): verdict and worst metrics."""
    run = closed_loop_nonlinear(
        schedule, StepScenario(wind_speed=wind), start=start, vehicle=vehicle
    )
    m = run["metrics"]
    fails = judge(m)
    return {"pass": not fails, "failures": fails, **_worst(m)}


def _cell(p: dict) -> str:
    """One table cell: T no trim, U unstable, P/F flown pass/fail, p/f inferred from the
    nominal's flown verdict, - no verdict."""
    if not p.get("trim"):
        return "T"
    if not p.get("stable"):
        return f"U {p['decay']:+.3f}"
    nl = p.get("nonlinear")
    if nl is None:
        return f"- {p['decay']:.3f}"
    mark = ("P" if nl["pass"] else "F") if not nl.get("inferred") else ("p" if nl["pass"] else "f")
    return f"{mark} {p['decay']:.3f}"


def format_table(result: dict) -> str:
    """Markdown: one row per coefficient value, one column per wind (see :func:`_cell`)."""
    winds = result["winds"]
    head = "| coefficient | value | " + " | ".join(f"{w:g} m/s" for w in winds) + " | summary |"
    lines = [head, "|" + "---|" * (len(winds) + 3)]
    for row in result["rows"]:
        pts = row["points"]
        n_trim = sum(bool(p.get("trim")) for p in pts)
        n_stab = sum(bool(p.get("stable")) for p in pts)
        n_pass = sum(bool(p.get("nonlinear", {}).get("pass")) for p in pts)
        nom = " (nominal)" if row["nominal"] else ""
        lines.append(
            f"| {row['key']} | {row['value']:+.4g}{nom} | "
            + " | ".join(_cell(p) for p in pts)
            + f" | trim {n_trim}/{len(pts)}, stable {n_stab}/{len(pts)}, "
            f"targets {n_pass}/{len(pts)} |"
        )
    return "\n".join(lines)


def plot(result: dict, path: Path) -> None:
    """Slowest closed-loop decay against coefficient value and wind, one panel per
    coefficient; markers give the targets' verdict."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    keys = [k for k in SECTIONS if any(r["key"] == k for r in result["rows"])]
    # at least the suptitle's width, for a single panel
    fig = Figure(figsize=(max(5.0 * len(keys), 10.0), 4.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(keys), squeeze=False)[0]
    winds = result["winds"]
    sc = None
    for ax, key in zip(axes, keys, strict=True):
        rows = [r for r in result["rows"] if r["key"] == key]
        for r in rows:
            for p in r["points"]:
                w = p["wind_mps"]
                if not p.get("trim"):
                    ax.plot(r["value"], w, "kx", ms=9)
                    continue
                sc = ax.scatter(
                    r["value"], w, c=[p["decay"]], cmap="RdYlGn", vmin=-0.05, vmax=0.05, s=160
                )
                nl = p.get("nonlinear")
                if nl is not None:
                    ax.plot(
                        r["value"], w, "o" if nl["pass"] else "s", ms=5, mfc="none",
                        mec="k" if not nl.get("inferred") else "grey",
                    )  # fmt: skip
        rng = result["ranges"][key]
        ax.axvline(rng["nominal"], color="grey", ls=":", lw=1)
        ax.set_xlabel(f"{key} [{rng['unit']}]")
        ax.set_yticks(winds)
        ax.set_ylabel("wind [m/s]")
        ax.set_title(key, fontsize=10)
        ax.grid(alpha=0.3)
    if sc is not None:
        fig.colorbar(sc, ax=list(axes), label="slowest closed-loop decay [1/s] (< 0 grows)")
    fig.suptitle(
        f"{result['vehicle']}: trim (x: none), stability (colour), targets "
        "(o pass, square fail; grey: inferred from the nominal)"
    )
    fig.savefig(path, dpi=100)


def _stderr(msg: str) -> None:
    sys.stderr.write(msg + "\n")
    sys.stderr.flush()


def study(
    vehicle: Vehicle,
    params=tuple(SECTIONS),
    points: int = 5,
    winds=DEFAULT_WINDS,
    max_flights: int = 40,
    fly_nonlinear: bool = True,
    progress=_stderr,
) -> dict:
    """Run the study (see the module docstring); returns a JSON-ready dict."""
    t0 = time.perf_counter()
    winds = sorted({float(w) for w in winds})
    for w in winds:
        if not ENVELOPE[0] <= w <= ENVELOPE[1]:
            raise SensitivityError(
                f"--winds: {w:g} m/s is outside the envelope {ENVELOPE[0]:g}-{ENVELOPE[1]:g} m/s"
            )
    for p in params:
        if p not in SECTIONS:
            raise SensitivityError(
                f"--params: unknown coefficient {p!r}; expected {list(SECTIONS)}"
            )
    ranges = derived_ranges(vehicle)
    progress(f"sensitivity: {vehicle.name}: nominal schedule at {len(winds)} winds")
    sched_by_wind = nominal_schedule(vehicle, winds)
    designs = [d for d in sched_by_wind.values() if not isinstance(d, str)]
    if not designs:
        raise SensitivityError(
            f"{vehicle.name}: no wind of the schedule has a design ("
            + next(iter(sched_by_wind.values()))
            + ")"
        )
    no_design = {w: why for w, why in sched_by_wind.items() if isinstance(why, str)}
    for w, why in no_design.items():
        progress(f"sensitivity: {w:g} m/s has no design ({why}); its nearest point's gains fly")

    def design_at(w):
        return min(designs, key=lambda d: abs(d.wind_speed - w))

    flights = 0
    # the nominal vehicle first: its linear summaries and flown verdicts are the reference
    nominal_pts = []
    for w in winds:
        p = screen_point(vehicle, w, design_at(w))
        if p.get("stable") and fly_nonlinear:
            p["nonlinear"] = fly(vehicle, w, designs, p["_start"])
            flights += 1
        nominal_pts.append(p)
        progress(
            f"sensitivity: nominal {w:g} m/s: "
            + ("no trim" if not p["trim"] else f"decay {p['decay']:+.4f} /s")
            + (
                f", targets {'PASS' if p['nonlinear']['pass'] else 'FAIL'}"
                if "nonlinear" in p
                else ""
            )
            + f" ({time.perf_counter() - t0:.0f} s)"
        )
    nominal_by_wind = dict(zip(winds, nominal_pts, strict=True))
    rows = []
    todo = [(k, v) for k in params for v in ranges[k].grid(points)]
    for i, (key, value) in enumerate(todo):
        is_nom = value == ranges[key].nominal
        if is_nom:
            pts = [dict(p) for p in nominal_pts]
        else:
            veh = perturbed(vehicle, key, value)
            pts = []
            for w in winds:
                p = screen_point(veh, w, design_at(w))
                ref = nominal_by_wind[w]
                if p.get("stable"):
                    moved = "linear" in ref and _moved(p["linear"], ref["linear"])
                    if "nonlinear" in ref and not moved:
                        p["nonlinear"] = {**ref["nonlinear"], "inferred": True}
                    elif fly_nonlinear and flights < max_flights:
                        p["nonlinear"] = fly(veh, w, designs, p["_start"])
                        flights += 1
                pts.append(p)
        rows.append({"key": key, "value": value, "nominal": is_nom, "points": pts})
        n_st = sum(bool(p.get("stable")) for p in pts)
        n_tr = sum(bool(p.get("trim")) for p in pts)
        progress(
            f"sensitivity: {key} = {value:+.4g} ({i + 1}/{len(todo)}): trims {n_tr}/{len(pts)}, "
            f"stable {n_st}/{len(pts)}, flights so far {flights} "
            f"({time.perf_counter() - t0:.0f} s)"
        )
    for r in rows:
        for p in r["points"]:
            p.pop("_start", None)
    return {
        "vehicle": vehicle.name,
        "vehicle_file": vehicle.source,
        "winds": winds,
        "no_design": no_design,
        "ring_geometry": ring_geometry(vehicle),
        "munk_Cm_alpha": munk_pitch_slope(vehicle),
        "ranges": {k: ranges[k].__dict__ for k in params},
        "screen_tolerance": SCREEN_TOLERANCE,
        "flights": flights,
        "max_flights": max_flights,
        "rows": rows,
        "elapsed_s": time.perf_counter() - t0,
    }


def write_report(result: dict, out: Path) -> str:
    """Write sensitivity.md / .json / .png into ``out``; returns the markdown table."""
    out.mkdir(parents=True, exist_ok=True)
    table = format_table(result)
    g = result["ring_geometry"]
    lines = [
        f"# Sensitivity to the estimated numbers: {result['vehicle']}",
        "",
        f"Vehicle file: `{result['vehicle_file']}`. The shroud as an annular wing: outer "
        f"diameter {g['diameter_m']:.2f} m, chord {g['chord_m']:.2f} m, D/l "
        f"{g['aspect_ratio']:.3f}; A_throat read as the {g['reference_is']}. Munk Cm_alpha "
        f"of the equivalent ellipsoid: {result['munk_Cm_alpha']:+.4g} /rad.",
        "",
        "| coefficient | nominal | range | unit | source |",
        "|---|---|---|---|---|",
    ]
    for k, r in result["ranges"].items():
        lines.append(
            f"| {k} | {r['nominal']:+.4g} | {r['low']:+.4g} .. {r['high']:+.4g} | {r['unit']} "
            f"| {r['source']} |"
        )
    lines += [
        "",
        "Cells: slowest closed-loop decay (1/s) of the perturbed plant linearised at 150 m, "
        "10 deg with the nominal vehicle's schedule gains, after a verdict of the paper's "
        "test on the nonlinear plant (2 % settling <= 40 s, overshoot <= 10 %, recovery <= "
        "40 s, no slack, below the working load): P / F flown pass / fail; p / f the "
        "nominal's flown verdict, the linear response having moved less than "
        f"{SCREEN_TOLERANCE['seconds']:g} s / {100 * SCREEN_TOLERANCE['overshoot']:g} % "
        "from the nominal's; U unstable (linear, not flown); T no trim at 10 or 5 deg; "
        "- no verdict (flight budget).",
        "",
        table,
        "",
    ]
    if result["no_design"]:
        lines += ["Schedule points without a design (their nearest point's gains fly there):", ""]
        lines += [f"* {w:g} m/s: {why}" for w, why in result["no_design"].items()]
        lines.append("")
    why = sorted(
        {
            f"{r['key']} = {r['value']:+.4g} at {p['wind_mps']:g} m/s: {p['why']}"
            for r in result["rows"]
            for p in r["points"]
            if not p.get("trim")
        }
    )
    if why:
        lines += ["Trims not found:", ""] + [f"* {w}" for w in why] + [""]
    fails = sorted(
        {
            f"{r['key']} = {r['value']:+.4g} at {p['wind_mps']:g} m/s: "
            + "; ".join(p["nonlinear"]["failures"])
            for r in result["rows"]
            for p in r["points"]
            if "nonlinear" in p
            and not p["nonlinear"].get("inferred")
            and not p["nonlinear"]["pass"]
            and (not r["nominal"] or r["key"] == result["rows"][0]["key"])  # the nominal once
        }
    )
    if fails:
        lines += ["Flown and missed the targets:", ""] + [f"* {f}" for f in fails] + [""]
    lines += ["![sensitivity](sensitivity.png)", ""]
    (out / "sensitivity.md").write_text("\n".join(lines))
    (out / "sensitivity.json").write_text(json.dumps(json_ready(result), indent=1))
    plot(result, out / "sensitivity.png")
    return table


def run(args) -> int:
    vehicle = load_vehicle(args.vehicle)
    result = study(
        vehicle,
        params=tuple(args.params),
        points=args.points,
        winds=args.winds,
        max_flights=args.max_flights,
        fly_nonlinear=not args.no_fly,
    )
    table = write_report(result, Path(args.out))
    print(table)
    print(f"wrote {Path(args.out) / 'sensitivity.md'}, sensitivity.json, sensitivity.png "
          f"in {result['elapsed_s']:.0f} s ({result['flights']} nonlinear flights)")  # fmt: skip
    return 0


def _points(text: str) -> int:
    """A whole number >= 3 (argparse type): the points of a range."""
    v = nonnegative_int(text)
    if v < 3:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 3, got {text!r}")
    return v


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "sensitivity",
        help="trim, stability and the paper's targets as cp_dx, Cm_alpha, Cn_beta, CY_beta and "
        "the tethers' axial damping ratio move",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--vehicle", default=None, help="vehicle TOML file (default: bat35)")
    p.add_argument(
        "--params",
        nargs="+",
        choices=list(SECTIONS),
        default=list(SECTIONS),
        help="numbers to move",
    )
    p.add_argument("--points", type=_points, default=5, help="values per coefficient (>= 3)")
    p.add_argument(
        "--winds",
        type=positive_float,
        nargs="+",
        default=list(DEFAULT_WINDS),
        help="winds of the schedule to check, m/s (4-25)",
    )
    p.add_argument(
        "--max-flights",
        type=nonnegative_int,
        default=40,
        help="most nonlinear flights (default 40)",
    )
    p.add_argument("--no-fly", action="store_true", help="linear screen only")
    p.set_defaults(func=run)
    return p


__all__ = [
    "DAMPING_RANGE",
    "LINE_PARAMS",
    "PARAMS",
    "SECTIONS",
    "Range",
    "SensitivityError",
    "derived_ranges",
    "munk_pitch_slope",
    "ring_geometry",
    "ring_lift_slopes",
    "study",
]
