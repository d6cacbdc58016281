"""``lta design``: the control design at a trim (or a gain schedule), its firmware parameter
file and a report with plots.

    lta design --wind 8 --altitude 150 --pitch 10 [--roll-output] [--eps E ..] [--p P ..]
               [--schedule] [--tune] --out DIR

Writes into DIR:

* ``design.json``: :meth:`tools.design.control_design.Design.to_json_dict` of the design at the
  requested trim (A, B, C of the full 18-state model; K, Kp, Ki in that space, so that
  u = u0 - K (x - x0) + Kp e + Ki integral(e), e = r - C x; the allocation; eps and p; the
  discrete versions; the state, input and output names in order; the eigenvalues open and
  closed loop; the trim), plus the trim's loads, the named open-loop modes, the stability
  margins of the discrete loop, the linear-vs-nonlinear check and the step-response
  metrics, and (with ``--schedule``) the eps and p of every schedule point.
* ``gains.parm``: the firmware's ``SCH<p>_*`` parameters (MAVLink names, ``NAME VALUE``
  lines) and CTL_ENABLE_ROLL; with ``--schedule`` the whole schedule (``--winds``, default
  10 points from 4 to 25 m/s), without it a one-point schedule (the schedule over
  ``--winds`` is still built, for the report's plot).
* ``report.md`` with ``open_loop_poles.png``, ``modes_vs_wind.png``,
  ``closed_loop_poles.png``, ``linear_check.png``, ``step_response.png``,
  ``schedule.png`` and, with ``--tune``, ``tuning.png`` (plus ``tuning.json`` and
  ``tuned_table.py``).

eps and p: ``--eps``/``--p`` (one value for every output or one per output) if given;
else with ``--tune`` the search of :mod:`tools.design.tuning` (at the design wind, or at every
schedule point with ``--schedule``); else ``--tuning FILE`` (a tuning.json); else the
tuned table of :mod:`tools.design.schedule_builder` (:data:`~tools.design.schedule_builder.TUNED`).
An unreachable trim (:class:`plant_sim.errors.TrimError`) or an allocation that cannot be
inverted (:class:`tools.design.control_design.DesignError`) is a user error: one line on stderr,
exit status 2.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from firmware.parameters import BY_NAME, read_parm, write_parm
from plant_sim.errors import TrimError
from plant_sim.force_ratio import DEFAULT_VEHICLE, GAS_DENSITIES, case_from_file
from plant_sim.trim import trim
from plant_sim.vehicle import Vehicle, load_vehicle
from tools.cli_args import finite_float, nonnegative_float, positive_float, positive_int
from tools.design import tuning as tuning_mod
from tools.design.control_design import Design, DesignError, design, simulate_linear, step_metrics
from tools.design.envelope_design import (
    DESIGNS,
    OUTPUTS3,
    SPLIT_ALT_ACC,
    build_envelope_schedule,
    flight_settings,
    load_split_tuning,
)
from tools.design.linearise import (
    OUTPUT_NAMES,
    check_against_nonlinear,
    constant_stretch,
    linearise,
    name_modes,
)
from tools.design.nonlinear_check import StepScenario, closed_loop_linear, closed_loop_nonlinear
from tools.design.schedule_builder import (
    DEFAULT_WINDS,
    TUNED,
    build_schedule,
    schedule_params,
    tuned_eps_p,
)
from tools.json_out import json_ready

log = logging.getLogger("design")

#: The open-loop check's perturbation: 0.1 m of altitude and 0.2 deg of pitch at constant
#: tether stretch (see tools.design.linearise.constant_stretch), over 60 s.
CHECK_PERTURBATION = {"altitude": 0.1, "theta": math.radians(0.2)}
MODE_COLOURS = {
    "heave / tether stretch": "tab:blue",
    "pitch pendulum": "tab:orange",
    "roll pendulum": "tab:green",
    "surge": "tab:red",
    "sway": "tab:purple",
    "yaw": "tab:brown",
    "winch lag": "tab:pink",
    "winch integrator": "tab:gray",
}


def _progress(msg: str) -> None:
    sys.stderr.write(msg + "\n")
    sys.stderr.flush()


def _outputs(args) -> tuple[str, ...]:
    if args.outputs:
        return tuple(args.outputs)
    return ("altitude", "pitch", "roll") if args.roll_output else ("altitude", "pitch")


def _vehicle(args) -> Vehicle:
    return load_vehicle(args.vehicle)


# --------------------------------------------------------------------------------------
# Plots
# --------------------------------------------------------------------------------------


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_open_loop(modes: list[dict], path: Path, title: str) -> None:
    """Pole map of the open-loop eigenvalues, coloured by mode name (full and zoomed)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, zoom in zip(axes, (False, True), strict=True):
        seen = set()
        for m in modes:
            lam = m["eigenvalue"]
            if zoom and abs(lam) > 2.0:
                continue
            lab = m["name"] if m["name"] not in seen else None
            seen.add(m["name"])
            ax.plot(
                lam.real,
                lam.imag,
                "x",
                color=MODE_COLOURS.get(m["name"], "k"),
                ms=9,
                mew=2,
                label=lab,
            )
        ax.axvline(0, color="k", lw=0.8)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel("Re [1/s]")
        ax.set_ylabel("Im [rad/s]")
        ax.grid(alpha=0.3)
        ax.set_title("all modes" if not zoom else "|lambda| <= 2 1/s")
    axes[0].legend(fontsize=8, loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_modes_vs_wind(per_wind: list[tuple[float, list[dict]]], path: Path) -> None:
    """Real part and frequency of every named open-loop mode against wind speed."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(10, 8), sharex=True)
    seen = set()
    for w, modes in per_wind:
        for m in modes:
            lam = m["eigenvalue"]
            if lam.imag < 0:
                continue
            c = MODE_COLOURS.get(m["name"], "k")
            lab = m["name"] if m["name"] not in seen else None
            seen.add(m["name"])
            axes[0].plot(w, lam.real, "o", color=c, ms=4, label=lab)
            axes[1].plot(w, abs(lam.imag), "o", color=c, ms=4)
    axes[0].set_yscale("symlog", linthresh=0.01)
    axes[0].axhline(0, color="k", lw=0.8)
    axes[0].set_ylabel("Re(lambda) [1/s] (symlog)")
    axes[1].set_ylabel("|Im(lambda)| [rad/s]")
    axes[1].set_xlabel("wind speed [m/s]")
    for a in axes:
        a.grid(alpha=0.3)
    axes[0].legend(fontsize=8, ncol=2)
    fig.suptitle("Open-loop modes across the wind envelope (trim at the design altitude, pitch)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_closed_loop(d: Design, path: Path) -> None:
    """Closed-loop eigenvalues: continuous augmented loop and the discrete loop (mapped to
    s = ln z / dt, and on the z-plane near 1)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(15, 5))
    ec = d.eig_closed
    ed = d.eig_closed_discrete
    sd = np.log(ed.astype(complex)) / d.dt
    for ax, zoom in zip(axes[:2], (False, True), strict=True):
        sel = np.abs(ec) <= 2.0 if zoom else np.ones(len(ec), bool)
        seld = np.abs(sd) <= 2.0 if zoom else np.ones(len(sd), bool)
        ax.plot(ec[sel].real, ec[sel].imag, "x", ms=9, mew=2, label="continuous (K, Kp, Ki)")
        ax.plot(
            sd[seld].real,
            sd[seld].imag,
            "o",
            mfc="none",
            ms=9,
            label="discrete (Kd, Kp, Ki, 100 Hz) as ln z / dt",
        )
        ax.plot(
            d.eig_lqr[np.abs(d.eig_lqr) <= (2.0 if zoom else np.inf)].real,
            d.eig_lqr[np.abs(d.eig_lqr) <= (2.0 if zoom else np.inf)].imag,
            "+",
            ms=8,
            color="grey",
            label="LQR only (A - B K)",
        )
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlabel("Re [1/s]")
        ax.set_ylabel("Im [rad/s]")
        ax.grid(alpha=0.3)
        ax.set_title("s-plane" + (" (|s| <= 2)" if zoom else ""))
    axes[0].legend(fontsize=7)
    th = np.linspace(-0.1, 0.1, 200)
    axes[2].plot(np.cos(th), np.sin(th), "k-", lw=0.8, label="unit circle")
    near = np.abs(ed - 1) < 0.05
    axes[2].plot(ed[near].real, ed[near].imag, "o", mfc="none")
    axes[2].set_xlim(0.95, 1.005)
    axes[2].set_ylim(-0.03, 0.03)
    axes[2].set_title(f"z-plane near 1 (max |z| = {np.max(np.abs(ed)):.6f})")
    axes[2].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_linear_check(res: dict, path: Path) -> None:
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    t = res["t"]
    for ax, j, name, scale, unit in (
        (axes[0], 0, "altitude", 1.0, "m"),
        (axes[1], 1, "pitch", 180 / math.pi, "deg"),
    ):
        ax.plot(t, res["y_nl"][:, j] * scale, label="nonlinear")
        ax.plot(t, res["y_lin"][:, j] * scale, "--", label="linear")
        ax.set_ylabel(f"{name} deviation [{unit}]")
        ax.set_title(
            f"{name}: error {100 * res['rel_error'][name]:.2f} % of the linear peak", fontsize=9
        )
        ax.grid(alpha=0.3)
        ax.legend()
    axes[1].set_xlabel("time [s]")
    fig.suptitle("Open loop from a perturbed trim: nonlinear vs linear (winches held)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_step(nl: dict | None, lin: dict, sc: StepScenario, path: Path, title: str) -> None:
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(10, 10), sharex=True)
    for run, style, lab in ((lin, "--", "linear model"), (nl, "-", "nonlinear plant")):
        if run is None:
            continue
        axes[0].plot(run["t"], run["y"][:, 0], style, label=lab)
        axes[1].plot(run["t"], np.degrees(run["y"][:, 1]), style, label=lab)
    tg = sc.targets
    axes[0].axhline(tg[0], color="grey", lw=0.8, ls=":")
    axes[1].axhline(math.degrees(tg[1]), color="grey", lw=0.8, ls=":")
    if nl is not None:
        axes[2].plot(nl["t"], nl["tension"], lw=1)
        axes[2].set_ylabel("tension [N] (nonlinear)")
    axes[0].set_ylabel("altitude [m]")
    axes[1].set_ylabel("pitch [deg]")
    axes[2].set_xlabel("time [s]")
    if sc.t_disturbance is not None:
        for a in axes:
            a.axvline(sc.t_disturbance, color="grey", lw=0.8, ls=":")
    for a in axes:
        a.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_schedule(designs: list[Design], transitions: dict, path: Path) -> None:
    """The schedule entries against wind: Ki and Kp per winch and output, |Kd| per winch,
    with the buoyancy-to-aerodynamic transition speeds marked."""
    plt = _plt()
    w = np.array([d.wind_speed for d in designs])
    outs = designs[0].output_names
    fig, axes = plt.subplots(4, 1, figsize=(10, 13), sharex=True)
    winch = ("fore", "aft stbd", "aft port")
    for j, o in enumerate(outs):
        for i in range(3):
            ls = ("-", "--", ":")[i]
            axes[0].plot(
                w, [d.Ki[i, j] for d in designs], ls, marker="o", ms=3, label=f"Ki[{winch[i]}, {o}]"
            )
            axes[1].plot(
                w, [d.Kp[i, j] for d in designs], ls, marker="o", ms=3, label=f"Kp[{winch[i]}, {o}]"
            )
    for i in range(3):
        axes[2].plot(
            w,
            [np.linalg.norm(d.Kd[i]) for d in designs],
            marker="o",
            ms=3,
            label=f"|Kd[{winch[i]}, :]|",
        )
    for j, o in enumerate(outs):
        axes[3].plot(w, [d.eps[j] for d in designs], marker="o", label=f"eps {o} [1/s]")
        axes[3].plot(w, [d.p[j] for d in designs], marker="s", ls="--", label=f"p {o}")
    axes[0].set_ylabel("Ki [m/s per unit s]")
    axes[1].set_ylabel("Kp [m/s per unit]")
    axes[2].set_ylabel("|Kd row|")
    axes[3].set_ylabel("tuning")
    axes[2].set_yscale("log")
    axes[0].set_yscale("symlog", linthresh=0.01)
    axes[1].set_yscale("symlog", linthresh=0.01)
    for gas, (vl, vd) in transitions.items():
        for a in axes:
            a.axvline(vl, color="tab:red", lw=1, ls="--")
            a.axvline(vd, color="tab:purple", lw=1, ls="--")
        for v, lab, c in ((vl, "F_B = F_L", "tab:red"), (vd, "F_B = F_D", "tab:purple")):
            axes[3].annotate(
                f" {gas}: {lab} at {v:.1f} m/s",
                (v, 0.97),
                xycoords=("data", "axes fraction"),
                fontsize=7,
                va="top",
                color=c,
            )
    for a in axes:
        a.grid(alpha=0.3)
        a.legend(fontsize=6, ncol=3)
    axes[3].set_xlabel("wind speed [m/s]")
    fig.suptitle("Gain schedule entries (dashed lines: buoyancy-to-aerodynamic transitions)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


# --------------------------------------------------------------------------------------
# The job
# --------------------------------------------------------------------------------------


def transition_speeds(vehicle: Vehicle, vehicle_path, pitch_deg: float) -> dict:
    """(lift, drag) transition speeds (m/s) of the vehicle at its pitch, for its own lifting
    gas (named when it is one of the paper's)."""
    case = case_from_file(vehicle_path or DEFAULT_VEHICLE, pitch_deg)
    rho = float(vehicle.get("body", "gas_density"))
    name = next((g for g, r in GAS_DENSITIES.items() if abs(r - rho) < 1e-6), f"{rho:g} kg/m^3")
    try:
        return {name: case.transitions(rho)}
    except ValueError:
        return {}


def alt_acc(text: str) -> float:
    """CTL_ALT_ACC's value (argparse type): within the firmware's range for it."""
    value = nonnegative_float(text)
    d = BY_NAME["CTL_ALT_ACC"]
    if not d.minimum <= value <= d.maximum:
        raise argparse.ArgumentTypeError(
            f"expected {d.minimum:g}..{d.maximum:g} m/s^2 (CTL_ALT_ACC's range), got {text!r}"
        )
    return value


#: ``--setpoint-path``'s choices: the paper's step, or the firmware's set-point path
#: (:class:`tools.design.nonlinear_check.SetpointPath`).
SETPOINT_PATHS = ("step", "firmware")


def add_split_arguments(p, *, setpoint_path: bool = False):
    """The split designs' options that ``lta design``, ``compare-designs`` and
    ``tune-split`` share: ``--alt-acc``, ``--split-tuning`` and (``setpoint_path``) the
    step test's ``--setpoint-path``."""
    if setpoint_path:
        p.add_argument("--setpoint-path", choices=SETPOINT_PATHS, default="step",
                       help="step: the set-points step (the paper's test); firmware: the "
                            "steps flown through the firmware's ramps, acceleration limit "
                            "and reference feed-forward the design is flown with")  # fmt: skip
    p.add_argument("--alt-acc", type=alt_acc, default=SPLIT_ALT_ACC,
                   help="the split designs' altitude set-point acceleration limit "
                        "(CTL_ALT_ACC), m/s^2 (0: none; default: "
                        f"{SPLIT_ALT_ACC:g})")  # fmt: skip
    p.add_argument("--split-tuning", default=None, metavar="FILE",
                   help="the split designs' tuning per wind (a TOML file of [[point]] wind, "
                        "alpha, altitude_integral, pitch_integral; default: bat35's "
                        "SPLIT_TUNING)")  # fmt: skip


def _design_tuning(args, outputs, tuned_table) -> tuple[list, list, str]:
    """eps, p and where they came from: the command line (a missing one from the table),
    else the table (``--tuning FILE`` or the committed one), else the core's defaults."""
    e0, p0 = tuned_eps_p(args.wind, outputs, tuned_table)
    if args.eps is not None or args.p is not None:
        eps = args.eps if args.eps is not None else e0
        p = args.p if args.p is not None else p0
        return list(eps), list(p), "command line"
    if not tuned_table:
        src = "core defaults"
    elif args.tuning is not None:
        src = f"tuning file {args.tuning}"
    else:
        src = "tuned table (tools/design/schedule_builder.py TUNED)"
    return e0, p0, src


def _step_checks(d: Design, vehicle: Vehicle) -> dict:
    """The paper's test at this design: from (altitude, pitch - 5 deg) to (+10 m, pitch)."""
    sc = StepScenario(
        wind_speed=d.wind_speed,
        altitude=d.altitude,
        pitch=d.pitch - math.radians(5.0),
        pitch_target=d.pitch,
    )
    out: dict = {"scenario": sc.to_dict()}
    try:
        start = trim(vehicle, sc.wind_speed, sc.altitude, sc.pitch)
    except TrimError as exc:
        out["note"] = f"the start trim of the step test is unreachable: {exc}"
        return out
    idx = [OUTPUT_NAMES.index(o) for o in ("altitude", "pitch")]
    if not all(o in d.output_names for o in ("altitude", "pitch")):
        out["note"] = "the step test needs altitude and pitch among the outputs"
        return out
    lin = closed_loop_linear(d, sc, start=start, vehicle=vehicle)
    nl = closed_loop_nonlinear(d, sc, start=start, vehicle=vehicle)
    out["linear"] = lin["metrics"]
    out["nonlinear"] = nl["metrics"]
    out["_runs"] = (nl, lin, sc)
    out["final_values"] = {
        "linear": lin["y"][-1, idx].tolist(),
        "nonlinear": nl["y"][-1, idx].tolist(),
    }
    return out


def _fmt(v, nd=1):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "not settled"
    return f"{v:.{nd}f}"


def _metrics_rows(m: dict) -> list[str]:
    a, p = m["altitude"], m["pitch"]
    rec = m["recovery"]
    return [
        f"| altitude | {_fmt(a['rise_time'])} | {_fmt(a['settling_time'])} | "
        f"{_fmt(100 * a['overshoot'])} | {a['final_error']:.3g} m | {_fmt(rec['altitude_s'])} |",
        f"| pitch | {_fmt(p['rise_time'])} | {_fmt(p['settling_time'])} | "
        f"{_fmt(100 * p['overshoot'])} | {p['final_error_deg']:.3g} deg | {_fmt(rec['pitch_s'])} |",
    ]


def write_report(out: Path, ctx: dict) -> Path:
    d: Design = ctx["design"]
    lines = [
        f"# Control design at {d.wind_speed:g} m/s, {d.altitude:g} m, "
        f"{math.degrees(d.pitch):g} deg",
        "",
        f"Outputs: {', '.join(d.output_names)}; allocation "
        + (
            "pseudo-inverse G0^T (G0 G0^T)^-1 (3 winches, 2 outputs)"
            if len(d.output_names) < 3
            else "inverse of the square G(0)"
        )
        + f"; loop period {d.dt * 1000:g} ms.",
        f"Tuning: eps = {', '.join(f'{v:g}' for v in d.eps)} 1/s, p = "
        f"{', '.join(f'{v:g}' for v in d.p)} (from the {ctx['tuning_source']}).",
        f"Relative degree per output: {d.relative_degree} (Penttinen-Koivo remedy: the first "
        "non-zero Markov parameter C A^(r-1) B replaces CB).",
        f"Stability margins of the discrete loop: PI gain margin "
        f"{ctx['margins']['gain_margin']:.2f}, slowest decay "
        f"{ctx['margins']['decay_rate']:.4f} 1/s; closed loop stable: {d.stable}.",
        "",
        "## Open-loop eigenvalues and modes",
        "",
        "![open-loop poles](open_loop_poles.png)",
        "",
        "| mode | eigenvalue [1/s] | frequency [rad/s] | damping | dominant states |",
        "|---|---|---|---|---|",
    ]
    for m in ctx["modes"]:
        lam = m["eigenvalue"]
        if lam.imag < -1e-12:
            continue
        im = f" +- {lam.imag:.4g}j" if abs(lam.imag) > 1e-12 else ""
        lines.append(
            f"| {m['name']} | {lam.real:.4g}{im} | {m['frequency']:.4g} | "
            f"{_fmt(m['damping'], 3)} | {', '.join(m['dominant'])} |"
        )
    lines += [
        "",
        "## Modes across the envelope",
        "",
        "![modes vs wind](modes_vs_wind.png)",
        "",
        "## Closed-loop eigenvalues",
        "",
        f"Slowest continuous closed-loop eigenvalue: {np.max(d.eig_closed.real):.4f} 1/s; "
        f"largest discrete |z|: {np.max(np.abs(d.eig_closed_discrete)):.6f}.",
        "",
        "![closed-loop poles](closed_loop_poles.png)",
        "",
        "## Linear model against the nonlinear plant (60 s, open loop)",
        "",
    ]
    chk = ctx["linear_check"]
    lines += [
        "Both start from the trim perturbed by 0.1 m of altitude and 0.2 deg of pitch at "
        "constant tether stretch, winches held. Metric: max |y_nl - y_lin| / max |y_lin| per "
        f"output; bound {100 * chk['bound']:.0f} %.",
        "",
        f"altitude {100 * chk['rel_error']['altitude']:.2f} %, pitch "
        f"{100 * chk['rel_error']['pitch']:.2f} %, roll {100 * chk['rel_error']['roll']:.2f} %"
        f": {'within' if chk['ok'] else 'OUTSIDE'} the bound.",
        "",
        "![linear check](linear_check.png)",
        "",
        "## Step response (the paper's test at this design)",
        "",
    ]
    st = ctx["steps"]
    if "note" in st:
        lines.append(f"Not run: {st['note']}.")
    else:
        sc = st["scenario"]
        lines += [
            f"From the trim at {sc['altitude']:g} m, {sc['pitch_deg']:g} deg: set-points step "
            f"to +{sc['altitude_step']:g} m and {sc['pitch_target_deg']:g} deg at "
            f"{sc['t_step']:g} s; mean wind +{sc['wind_step']:g} m/s at "
            f"{sc['t_disturbance']:g} s. Fixed gains (this design).",
            "",
            "| run | output | rise [s] | 2 % settling [s] | overshoot [%] | final error | "
            "recovery [s] |",
            "|---|---|---|---|---|---|---|",
        ]
        for key, lab in (("linear", "linear model"), ("nonlinear", "nonlinear + firmware")):
            for row in _metrics_rows(st[key]):
                lines.append(f"| {lab} " + row)
        nm = st["nonlinear"]
        lines += [
            "",
            f"Nonlinear: tension {nm['tension_min_N']:.0f} .. {nm['tension_max_N']:.0f} N "
            f"(working load {nm['working_load_N']:.0f} N; slack: "
            f"{'yes' if nm['slack'] else 'no'}), peak winch speed "
            f"{nm['peak_winch_speed_mps']:.2f} m/s (limit {nm['speed_limit_mps']:.2f}).",
            "",
            "",
            "The linear model runs without the winch speed and acceleration limits (as the "
            "paper's); with gains tuned on the nonlinear plant its first seconds can be much "
            "more violent than the limited loop's.",
            "",
            "![step response](step_response.png)",
        ]
    lines += [
        "",
        "## Gain schedule",
        "",
        f"{len(ctx['schedule'])} points, {', '.join(f'{x.wind_speed:g}' for x in ctx['schedule'])}"
        " m/s"
        + (
            " (written to gains.parm)"
            if ctx["scheduled"]
            else " (for this plot; gains.parm holds the one-point schedule)"
        )
        + ". Transition speeds (force ratio, eqs. 16-17, at the design pitch): "
        + "; ".join(
            f"{g}: F_B = F_L at {a:.2f} m/s, F_B = F_D at {b:.2f} m/s"
            for g, (a, b) in ctx["transitions"].items()
        )
        + ".",
        "",
        "| wind [m/s] | eps | p |",
        "|---|---|---|",
    ]
    for x in ctx["schedule"]:
        lines.append(
            f"| {x.wind_speed:g} | {', '.join(f'{v:.4g}' for v in x.eps)} | "
            f"{', '.join(f'{v:.4g}' for v in x.p)} |"
        )
    lines += ["", "![schedule](schedule.png)", ""]
    if ctx.get("tuning"):
        lines += ["## Tuning search", "", "| wind [m/s] | result |", "|---|---|"]
        for w, r in sorted(ctx["tuning"].items()):
            lines.append(f"| {w:g} | {tuning_mod.describe(r.best)} |")
        lines += ["", "![tuning](tuning.png)", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def run(args) -> int:
    t0 = time.perf_counter()
    vehicle = _vehicle(args)
    outputs = _outputs(args)
    pitch = math.radians(args.pitch)
    if args.tune and (args.eps is not None or args.p is not None):
        raise DesignError("--tune searches eps and p: do not give --eps or --p with it")
    winds = sorted(set(args.winds)) if args.schedule else None
    if winds is not None and len(winds) < 2:
        raise DesignError("--schedule needs at least two --winds")
    # the design point first: an unreachable trim or a singular allocation fails here,
    # before anything is written
    tr = trim(vehicle, args.wind, args.altitude, pitch)
    lin = linearise(tr)
    tuned_table = TUNED
    if args.tuning is not None:
        tuned_table = tuning_mod.load_tuning(args.tuning)
    eps, p, source = _design_tuning(args, outputs, tuned_table)
    d = design(tr, outputs=outputs, eps=eps, p=p, dt=args.dt, lin=lin)
    tune_results = None
    if args.tune:
        tune_winds = winds if winds is not None else [args.wind]
        _progress(f"design: tuning (eps, p) at {', '.join(f'{w:g}' for w in tune_winds)} m/s")
        tune_results = tuning_mod.tune(
            tune_winds, args.altitude, pitch, vehicle=vehicle, workers=args.workers
        )
        tuned_table = tuning_mod.tuned_table(tune_results)
        source = "tuning search of this run"
        eps, p = tuned_eps_p(args.wind, outputs, tuned_table)
        d = design(tr, outputs=outputs, eps=eps, p=p, dt=args.dt, lin=lin)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # schedule (always built for the plot; written to gains.parm only with --schedule)
    sched_winds = winds if winds is not None else sorted(set(args.winds))
    _progress(f"design: schedule over {len(sched_winds)} wind speeds")
    sched_kw = {}
    if args.eps is not None or args.p is not None:
        sched_kw = {"eps": eps, "p": p}
    try:
        if args.design != "paper":
            # the whole-envelope LQ servo (tools/design/envelope_design.py); roll at every point
            split = {}
            if args.split_tuning and args.design.startswith("lqi-split"):
                split = {"split_table": load_split_tuning(args.split_tuning)}
            schedule = build_envelope_schedule(
                vehicle, sched_winds, args.design, args.altitude, pitch,
                outputs=args.outputs or OUTPUTS3, dt=args.dt, **split,
            )  # fmt: skip
            d = min(schedule, key=lambda x: abs(x.wind_speed - args.wind))
            outputs = d.output_names
        else:
            schedule = build_schedule(
                vehicle,
                sched_winds,
                args.altitude,
                pitch,
                outputs=outputs,
                dt=args.dt,
                tuning=tuned_table,
                **sched_kw,
            )
    except (TrimError, DesignError) as exc:
        if args.schedule:
            raise
        log.warning("schedule plot skipped: %s", exc)
        schedule = [d]
    params = schedule_params(schedule if args.schedule else [d])
    # roll on where any point of the schedule controls it (the split designs leave it out
    # at some winds only: the zero columns there say so)
    designs = schedule if args.schedule else [d]
    params["CTL_ENABLE_ROLL"] = 1.0 if any("roll" in x.output_names for x in designs) else 0.0
    params.update(flight_settings(d, args.alt_acc))  # the feed-forwards and shaping
    write_parm(
        out / "gains.parm",
        params,
        f"lta design: {'gain schedule' if args.schedule else 'one-point schedule'} at "
        f"{args.altitude:g} m, {args.pitch:g} deg; outputs {', '.join(outputs)}",
    )
    read_parm(out / "gains.parm")  # the file must read back (names and numbers)
    # checks
    _progress("design: open-loop modes, linear check, step response")
    modes = name_modes(lin)
    per_wind = [
        (x.wind_speed, name_modes(SimpleNamespace(A=x.A, state_names=x.state_names)))
        for x in schedule
    ]
    dx = constant_stretch(tr, CHECK_PERTURBATION)
    chk = check_against_nonlinear(tr, lin, dx, duration=60.0)
    steps = _step_checks(d, vehicle)
    margins = tuning_mod.stability_margins(d)
    transitions = transition_speeds(vehicle, args.vehicle, args.pitch)
    # plots
    title = f"{args.wind:g} m/s, {args.altitude:g} m, {args.pitch:g} deg"
    plot_open_loop(modes, out / "open_loop_poles.png", f"Open-loop eigenvalues at {title}")
    plot_modes_vs_wind(per_wind, out / "modes_vs_wind.png")
    plot_closed_loop(d, out / "closed_loop_poles.png")
    plot_linear_check(chk, out / "linear_check.png")
    lin_step = simulate_linear(d, [10.0] + [math.radians(5.0)] * (len(outputs) - 1), 120.0, 0.05)
    if "_runs" in steps:
        nl, lr, sc = steps.pop("_runs")
        plot_step(nl, lr, sc, out / "step_response.png", f"Step response at {title}")
    plot_schedule(schedule, transitions, out / "schedule.png")
    if tune_results is not None:
        paths = tuning_mod.write_outputs(tune_results, out)
        _progress(f"design: tuning table written to {paths['table']}")
    # design.json
    blob = d.to_json_dict()
    blob["trim"]["details"] = tr.to_dict()
    blob["open_loop_modes"] = [
        {
            **{k: v for k, v in m.items() if k != "eigenvalue"},
            "eigenvalue": [m["eigenvalue"].real, m["eigenvalue"].imag],
        }
        for m in modes
    ]
    blob["stability_margins"] = margins
    blob["tuning_source"] = source
    blob["linear_check"] = {
        k: chk[k] for k in ("rel_error", "abs_error", "peak_linear", "max_rel_error", "bound", "ok")
    }
    blob["linear_check"]["perturbation"] = {"altitude_m": 0.1, "pitch_deg": 0.2, "duration_s": 60.0}
    blob["step_linear_unit_steps"] = {
        name: step_metrics(lin_step["t"], lin_step["y"][:, j], lin_step["r"][j])
        for j, name in enumerate(outputs)
    }
    blob["step_test"] = steps
    blob["schedule"] = {
        "written": bool(args.schedule),
        "points": [
            {"wind_speed_mps": x.wind_speed, "eps": x.eps.tolist(), "p": x.p.tolist()}
            for x in schedule
        ],
    }
    blob["transition_speeds_mps"] = {g: {"lift": a, "drag": b} for g, (a, b) in transitions.items()}
    (out / "design.json").write_text(json.dumps(json_ready(blob), indent=1))
    ctx = dict(
        design=d,
        tuning_source=source,
        margins=margins,
        modes=modes,
        linear_check=chk,
        steps=steps,
        schedule=schedule,
        scheduled=bool(args.schedule),
        transitions=transitions,
        tuning=tune_results,
    )
    write_report(out, ctx)
    print(
        f"design at {title}: outputs {', '.join(outputs)}; eps "
        f"{', '.join(f'{v:g}' for v in d.eps)}, p {', '.join(f'{v:g}' for v in d.p)}; "
        f"stable {d.stable}"
    )
    if "nonlinear" in steps:
        m = steps["nonlinear"]
        print(
            f"  nonlinear step test: settling altitude {_fmt(m['altitude']['settling_time'])} s,"
            f" pitch {_fmt(m['pitch']['settling_time'])} s; overshoot "
            f"{100 * m['altitude']['overshoot']:.1f} / {100 * m['pitch']['overshoot']:.1f} %"
        )
    print(
        f"  wrote {out / 'design.json'}, {out / 'gains.parm'} "
        f"({int(params['SCH_COUNT'])} schedule points), {out / 'report.md'} "
        f"in {time.perf_counter() - t0:.1f} s"
    )
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "design",
        help="LQR + multivariable PI design, gains.parm and a report",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--wind", type=nonnegative_float, default=8.0, help="mean wind, m/s")
    p.add_argument("--altitude", type=positive_float, default=150.0, help="altitude, m")
    p.add_argument("--pitch", type=finite_float, default=10.0, help="pitch set-point, deg")
    p.add_argument(
        "--roll-output", action="store_true", help="roll as a third output (square 3x3 design)"
    )
    p.add_argument(
        "--outputs",
        nargs="+",
        choices=OUTPUT_NAMES,
        default=None,
        help="the controlled outputs, in order (overrides --roll-output)",
    )
    p.add_argument(
        "--eps",
        type=positive_float,
        nargs="+",
        default=None,
        help="Davison eps, 1/s: one value or one per output",
    )
    p.add_argument(
        "--p",
        type=nonnegative_float,
        nargs="+",
        default=None,
        help="Penttinen-Koivo p: one value or one per output",
    )
    p.add_argument(
        "--design",
        choices=DESIGNS,
        default="paper",
        help="paper: LQR + Davison / Penttinen-Koivo PI (the baseline); lqi, lqi-tension: "
        "the LQ servo with a prescribed decay (and a tension term), roll at every point; "
        "lqi-split(-ff): separate longitudinal and lateral LQ servos with a sensor-noise "
        "budget, scheduled over wind and pitch (and the anemometer feed-forward with a "
        "tension term)",
    )
    p.add_argument("--schedule", action="store_true", help="the whole gain schedule")
    p.add_argument(
        "--winds",
        type=positive_float,
        nargs="+",
        default=list(DEFAULT_WINDS),
        help="schedule wind speeds, m/s (default 10 points, 4-25)",
    )
    p.add_argument(
        "--tune",
        action="store_true",
        help="search eps and p on the nonlinear plant (tools/design/tuning.py)",
    )
    p.add_argument(
        "--tuning",
        type=Path,
        default=None,
        help="use the (eps, p) of an earlier --tune run (its tuning.json)",
    )
    p.add_argument("--workers", type=positive_int, default=None, help="processes for --tune")
    add_split_arguments(p)
    p.add_argument("--dt", type=positive_float, default=0.01, help="loop period, s")
    p.add_argument("--vehicle", default=None, help="vehicle TOML file (default: bat35)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.set_defaults(func=run)
    return p


__all__ = ["add_parser", "run", "transition_speeds", "write_report"]
