"""``lta paper``: the paper's Section VI reproduced, on the linear model (as the paper) and on
the nonlinear plant in closed loop with the discrete firmware controller.

    lta paper --out DIR [--winds W ...] [--workers N] [--vehicle FILE]

The test (:class:`tools.design.nonlinear_check.StepScenario`): from the trim at 150 m and 5 deg,
simultaneous set-point steps to 160 m and 10 deg at t = 0 (a 10 m and a 5 deg step), and a
+2 m/s step of the mean wind at t = 300 s; 400 s. The controller is the gain schedule of
``lta design --schedule`` (trim 150 m, 10 deg; eps and p per point from the tuned table of
:mod:`tools.design.schedule_builder`), interpolated by the mean wind as the firmware does; the
linear model is the design at the run's wind speed with fixed gains (continuous loop).

Writes into DIR:

* ``fig7_altitude.png`` and ``fig8_pitch.png``: altitude and pitch against time at 8 m/s,
  linear model and nonlinear plant (the paper's Figures 7 and 8);
* ``metrics.json``: per wind speed of the schedule, the metrics of both runs (rise time,
  2 % settling, overshoot, steady-state error per output, recovery time after the
  disturbance, minimum and maximum tension, peak winch speed) and the verdict against the
  issue's targets with the reasons of every failure;
* ``metrics.md``: the table (also printed) and the explanations; ``sweep.png``: the
  nonlinear responses at every wind speed.

Targets (:data:`TARGETS`, never loosened here): on the nonlinear plant, 2 % settling within
40 s for the 10 m altitude step and the 5 deg pitch step, overshoot at most 10 %, recovery
from the disturbance within 40 s, no tether ever slack, tension below the working load.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from plant_sim.trim import trim
from plant_sim.vehicle import Vehicle, load_vehicle
from tools.cli_args import positive_float, positive_int
from tools.design.control_design import Design
from tools.design.nonlinear_check import StepScenario, closed_loop_linear, closed_loop_nonlinear
from tools.design.schedule_builder import DEFAULT_WINDS, TUNED_SEARCH, build_schedule
from tools.json_out import json_ready

PAPER_WIND = 8.0  # m/s: the paper's linearisation wind (Figures 7 and 8)
DESIGN_ALTITUDE = 150.0  # m
DESIGN_PITCH = math.radians(10.0)  # rad
#: The issue's targets.
TARGETS = {
    "settling_s": 40.0,
    "overshoot": 0.10,
    "recovery_s": 40.0,
}


def _stderr(msg: str) -> None:
    sys.stderr.write(msg + "\n")
    sys.stderr.flush()


def judge(m: dict) -> list[str]:
    """The targets a nonlinear run misses, each with its number (empty: all met)."""
    fails = []
    for name in ("altitude", "pitch"):
        s = m[name]
        if not s["settling_time"] <= TARGETS["settling_s"]:
            ts = s["settling_time"]
            fails.append(
                f"{name} settling {ts:.1f} s > 40 s"
                if math.isfinite(ts)
                else f"{name} not settled to 2 % before the disturbance"
            )
        if not s["overshoot"] <= TARGETS["overshoot"]:
            fails.append(f"{name} overshoot {100 * s['overshoot']:.1f} % > 10 %")
        r = m["recovery"][f"{name}_s"]
        if not r <= TARGETS["recovery_s"]:
            fails.append(
                f"{name} recovery {r:.1f} s > 40 s"
                if math.isfinite(r)
                else f"{name} not recovered by the end of the run"
            )
    if m["diverged"]:
        fails.append("the run diverged")
    if m["slack"]:
        fails.append(f"slack tether (min tension {m['tension_min_N']:.0f} N)")
    if not m["tension_max_N"] < m["working_load_N"]:
        fails.append(
            f"tension {m['tension_max_N']:.0f} N above the working load {m['working_load_N']:.0f} N"
        )
    return fails


def run_wind(
    wind: float,
    schedule: list[Design],
    vehicle: Vehicle | None = None,
    scenario: StepScenario | None = None,
    keep_series: bool = False,
    setpoint_path=None,
    reference_model=None,
) -> dict:
    """Both runs of the paper's test at one wind speed; metrics, verdict, explanation.
    ``setpoint_path`` (:class:`tools.design.nonlinear_check.SetpointPath`): the nonlinear
    run flies the steps through the firmware's set-point path (None: steps);
    ``reference_model`` (:class:`tools.design.nonlinear_check.ModelReference`): through a
    model-following reference instead."""
    veh = vehicle or load_vehicle()
    sc = scenario or StepScenario(wind_speed=wind)
    start = trim(veh, wind, sc.altitude, sc.pitch)
    nl = closed_loop_nonlinear(schedule, sc, start=start, vehicle=veh, setpoint_path=setpoint_path,
                               reference_model=reference_model)  # fmt: skip
    # the linear model: the schedule point at this wind (or the nearest one)
    d = min(schedule, key=lambda x: abs(x.wind_speed - wind))
    lin = closed_loop_linear(d, sc, start=start, vehicle=veh)
    fails = judge(nl["metrics"])
    lin_fails = judge({**lin["metrics"], "slack": False, "tension_max_N": 0.0})
    out = {
        "wind_speed_mps": wind,
        "nonlinear": nl["metrics"],
        "linear": lin["metrics"],
        "linear_design_wind_mps": d.wind_speed,
        "eps": d.eps.tolist(),
        "p": d.p.tolist(),
        "pass": not fails,
        "failures": fails,
        "linear_failures": lin_fails,
        "final_values": {
            "nonlinear": [float(nl["y"][-1, 0]), math.degrees(nl["y"][-1, 1])],
            "linear": [float(lin["y"][-1, 0]), math.degrees(lin["y"][-1, 1])],
            "setpoint": [float(sc.targets[0]), math.degrees(sc.targets[1])],
        },
        "start_trim_tension_N": start.tension.tolist(),
    }
    rec = nl["metrics"]["recovery"]
    if len(schedule) > 1 and not all(v <= TARGETS["recovery_s"] for v in rec.values()):
        # diagnosis: the same test with the gains held at this wind's own design
        fixed = closed_loop_nonlinear(d, sc, start=start, vehicle=veh,
                                      setpoint_path=setpoint_path,
                                      reference_model=reference_model)["metrics"]  # fmt: skip
        out["fixed_gain_recovery_s"] = fixed["recovery"]
    if fails:
        out["why"] = explain(out, start, d, veh)
    if keep_series:
        dec = 10  # 0.1 s
        out["_series"] = {
            "t": nl["t"][::dec],
            "y_nl": nl["y"][::dec],
            "t_lin": lin["t"],
            "y_lin": lin["y"],
            "tension": nl["tension"][::dec],
        }
    return out


def explain(res: dict, start, d: Design, veh: Vehicle) -> str:
    """Why a wind speed misses its targets: what the linear model does with the same gains,
    how far the test's start is from the design trim, and what the tuning search found."""
    parts = []
    if not res["linear_failures"]:
        parts.append(
            "the linear model meets every target with the same gains, so the failure is the "
            "plant's nonlinearity"
        )
    else:
        parts.append(
            "the linear model with the same gains misses it too ("
            + "; ".join(res["linear_failures"])
            + ")"
        )
    fixed = res.get("fixed_gain_recovery_s")
    if fixed is not None:
        rec = res["nonlinear"]["recovery"]
        parts.append(
            f"the recovery is slow because of the scheduling: with the gains held at this "
            f"point's design it takes {fixed['altitude_s']:.1f} s (altitude) and "
            f"{fixed['pitch_s']:.1f} s (pitch) instead of {rec['altitude_s']:.1f} s and "
            f"{rec['pitch_s']:.1f} s, i.e. the gains interpolated toward the next point "
            "as the filtered wind rises recover worse than either point's own"
        )
    try:
        tr = trim(veh, d.wind_speed, d.altitude, d.pitch)
        ratio = float(np.max(tr.tension / start.tension))
        parts.append(
            f"the 5 -> 10 deg step at {res['wind_speed_mps']:g} m/s moves the trim tensions by "
            f"up to x{ratio:.2f} (aerodynamic lift grows with the square of the wind while the "
            "design is linearised at 10 deg), so the gains designed at the end point are "
            "mismatched at the start"
        )
    except Exception:  # noqa: BLE001 - the explanation must not fail the sweep
        pass
    found = TUNED_SEARCH.get(d.wind_speed)
    if found is not None and not found <= TARGETS["settling_s"]:
        parts.append(
            f"the (eps, p) search of tools/design/tuning.py (lta design --schedule --tune) "
            f"found no "
            f"candidate settling within 40 s here (its best worst-case settling: {found:.1f} s)"
            "; the schedule holds that best"
        )
    elif found is not None:
        parts.append(
            f"the search met the targets here on its shorter test with fixed gains "
            f"(worst-case settling {found:.1f} s); this run differs by the schedule's "
            "interpolation after the wind step and the longer settling window"
        )
    return "; ".join(parts)


def _run_wind_job(args):
    wind, schedule, vehicle, keep = args
    return run_wind(wind, schedule, vehicle, keep_series=keep)


def format_table(rows: list[dict]) -> str:
    """Markdown table of the nonlinear metrics per wind speed (altitude / pitch pairs)."""

    def f(v, nd=1, scale=1.0):
        if isinstance(v, str):
            return v
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return "-"
        if math.isinf(v):
            return "inf"
        return f"{v * scale:.{nd}f}"

    head = (
        "| wind m/s | rise s (alt/pitch) | 2 % settling s | overshoot % | ss error (m / deg) "
        "| recovery s | T min N | T max N | peak winch m/s | targets |"
    )
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        m = r["nonlinear"]
        a, p = m["altitude"], m["pitch"]
        rec = m["recovery"]
        lines.append(
            f"| {r['wind_speed_mps']:g} | {f(a['rise_time'])} / {f(p['rise_time'])} | "
            f"{f(a['settling_time'])} / {f(p['settling_time'])} | "
            f"{f(a['overshoot'], 1, 100)} / {f(p['overshoot'], 1, 100)} | "
            f"{f(a['final_error'], 3)} / {f(p['final_error_deg'], 3)} | "
            f"{f(rec['altitude_s'])} / {f(rec['pitch_s'])} | {f(m['tension_min_N'], 0)} | "
            f"{f(m['tension_max_N'], 0)} | {f(m['peak_winch_speed_mps'], 2)} | "
            f"{'PASS' if r['pass'] else 'FAIL'} |"
        )
    return "\n".join(lines)


def format_linear_table(rows: list[dict]) -> str:
    lines = [
        "| wind m/s | 2 % settling s (alt/pitch) | overshoot % | recovery s | meets |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        m = r["linear"]
        a, p = m["altitude"], m["pitch"]
        rec = m["recovery"]
        lines.append(
            f"| {r['wind_speed_mps']:g} | {a['settling_time']:.1f} / {p['settling_time']:.1f} | "
            f"{100 * a['overshoot']:.1f} / {100 * p['overshoot']:.1f} | "
            f"{rec['altitude_s']:.1f} / {rec['pitch_s']:.1f} | "
            f"{'yes' if not r['linear_failures'] else 'no'} |"
        )
    return "\n".join(lines)


def plot_figures(res: dict, sc: StepScenario, out: Path) -> list[Path]:
    """Figures 7 (altitude) and 8 (pitch) at one wind speed, both curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = res["_series"]
    paths = []
    for name, j, scale, unit, fname, fig_no in (
        ("Altitude", 0, 1.0, "m", "fig7_altitude.png", 7),
        ("Pitch angle", 1, 180 / math.pi, "deg", "fig8_pitch.png", 8),
    ):
        fig, ax = plt.subplots(figsize=(9, 4.5))
        ax.plot(s["t_lin"], s["y_lin"][:, j] * scale, "--", label="linear model (as the paper)")
        ax.plot(
            s["t"],
            s["y_nl"][:, j] * scale,
            "-",
            label="nonlinear plant + discrete firmware controller",
        )
        ax.axhline(sc.targets[j] * scale, color="grey", lw=0.8, ls=":", label="set-point")
        if sc.t_disturbance is not None:
            ax.axvline(
                sc.t_disturbance,
                color="grey",
                lw=0.8,
                ls="-.",
                label=f"+{sc.wind_step:g} m/s wind step",
            )
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{name.lower()} [{unit}]")
        ax.set_title(f"Figure {fig_no} - {name} vs Time ({res['wind_speed_mps']:g} m/s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
        fig.tight_layout()
        p = out / fname
        fig.savefig(p, dpi=100)
        plt.close(fig)
        paths.append(p)
    return paths


def plot_sweep(rows: list[dict], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 11), sharex=True)
    cmap = plt.get_cmap("viridis")
    ws = [r["wind_speed_mps"] for r in rows]
    for r in rows:
        s = r["_series"]
        c = cmap((r["wind_speed_mps"] - min(ws)) / max(1e-9, max(ws) - min(ws)))
        lab = f"{r['wind_speed_mps']:g} m/s" + ("" if r["pass"] else " (fails)")
        axes[0].plot(s["t"], s["y_nl"][:, 0], color=c, label=lab)
        axes[1].plot(s["t"], np.degrees(s["y_nl"][:, 1]), color=c)
        axes[2].plot(s["t"], s["tension"].max(axis=1), color=c)
    axes[0].set_ylabel("altitude [m]")
    axes[1].set_ylabel("pitch [deg]")
    axes[2].set_ylabel("largest tension [N]")
    axes[2].set_xlabel("time [s]")
    axes[0].legend(fontsize=7, ncol=2)
    for a in axes:
        a.grid(alpha=0.3)
    fig.suptitle("Nonlinear plant + gain-scheduled firmware controller, every schedule wind speed")
    fig.tight_layout()
    p = out / "sweep.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return p


def run(args) -> int:
    t0 = time.perf_counter()
    vehicle = load_vehicle(args.vehicle)
    winds = sorted(set(args.winds))
    out = Path(args.out)
    sched_winds = sorted(set(args.schedule_winds))
    _stderr(f"paper: gain schedule over {len(sched_winds)} wind speeds (tuned eps, p)")
    schedule = build_schedule(
        vehicle, sched_winds, DESIGN_ALTITUDE, DESIGN_PITCH, outputs=("altitude", "pitch")
    )
    out.mkdir(parents=True, exist_ok=True)
    run_winds = sorted(set(winds) | {PAPER_WIND})
    workers = max(1, min(args.workers or min(2, os.cpu_count() or 1), len(run_winds)))
    _stderr(f"paper: {len(run_winds)} wind speeds on {workers} processes (400 s each)")
    jobs = [(w, schedule, vehicle, True) for w in run_winds]
    results: dict[float, dict] = {}

    def done(r):
        results[r["wind_speed_mps"]] = r
        _stderr(
            f"paper: {r['wind_speed_mps']:g} m/s {'PASS' if r['pass'] else 'FAIL'} "
            f"({len(results)}/{len(run_winds)}, {time.perf_counter() - t0:.0f} s)"
        )

    if workers == 1:
        for j in jobs:
            done(_run_wind_job(j))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for r in pool.map(_run_wind_job, jobs):
                done(r)
    sc = StepScenario(wind_speed=PAPER_WIND)
    figs = plot_figures(results[PAPER_WIND], sc, out)
    rows = [results[w] for w in winds]
    plot_sweep(rows, out)
    table = format_table(rows)
    fails = [r for r in rows if not r["pass"]]
    lines = [
        "# Paper Section VI on the nonlinear plant",
        "",
        f"Scenario: from the trim at {sc.altitude:g} m, {math.degrees(sc.pitch):g} deg, steps "
        f"to +{sc.altitude_step:g} m and {math.degrees(sc.pitch_target):g} deg at "
        f"t = {sc.t_step:g} s, mean wind +{sc.wind_step:g} m/s at t = {sc.t_disturbance:g} s. "
        "Gain-scheduled discrete firmware controller (float32, 100 Hz), true state.",
        "",
        "Targets: 2 % settling <= 40 s, overshoot <= 10 %, recovery <= 40 s, no slack "
        "tether, tension below the working load.",
        "",
        "## Nonlinear plant",
        "",
        table,
        "",
        "## Linear model (the paper's way, fixed gains of the schedule point)",
        "",
        "No winch speed or acceleration limits (as the paper's linear model). The gains are "
        "tuned on the nonlinear plant, where the limits shape the first seconds of the "
        "response; on the unlimited linear model the same gains overshoot in pitch.",
        "",
        format_linear_table(rows),
        "",
    ]
    if fails:
        lines += ["## Wind speeds that miss the targets", ""]
        for r in fails:
            lines.append(
                f"* {r['wind_speed_mps']:g} m/s: "
                + "; ".join(r["failures"])
                + f". Why: {r['why']}."
            )
    else:
        lines.append("Every wind speed meets every target.")
    lines += [
        "",
        "![Figure 7](fig7_altitude.png)",
        "",
        "![Figure 8](fig8_pitch.png)",
        "",
        "![sweep](sweep.png)",
        "",
    ]
    (out / "metrics.md").write_text("\n".join(lines))
    blob = {
        "scenario": sc.to_dict(),
        "targets": TARGETS,
        "schedule": [
            {"wind_speed_mps": d.wind_speed, "eps": d.eps.tolist(), "p": d.p.tolist()}
            for d in schedule
        ],
        "figures_wind_mps": PAPER_WIND,
        "winds": [{k: v for k, v in r.items() if k != "_series"} for r in rows],
        "all_pass": not fails,
    }
    (out / "metrics.json").write_text(json.dumps(json_ready(blob), indent=1))
    print(table)
    for r in fails:
        print(f"  {r['wind_speed_mps']:g} m/s misses the targets: " + "; ".join(r["failures"]))
        print(f"    why: {r['why']}")
    print(
        f"wrote {figs[0]}, {figs[1]}, {out / 'metrics.json'}, {out / 'metrics.md'} "
        f"in {time.perf_counter() - t0:.0f} s"
    )
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "paper",
        help="the paper's Section VI: Figures 7-8 and the metrics per wind speed",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument(
        "--winds",
        type=positive_float,
        nargs="+",
        default=list(DEFAULT_WINDS),
        help="wind speeds of the metrics table, m/s (default: the schedule's)",
    )
    p.add_argument(
        "--schedule-winds",
        type=positive_float,
        nargs="+",
        default=list(DEFAULT_WINDS),
        help="wind speeds of the gain schedule, m/s",
    )
    p.add_argument("--workers", type=positive_int, default=None, help="processes (default 2)")
    p.add_argument("--vehicle", default=None, help="vehicle TOML file (default: bat35)")
    p.set_defaults(func=run)
    return p


__all__ = ["TARGETS", "add_parser", "explain", "format_table", "judge", "run", "run_wind"]
