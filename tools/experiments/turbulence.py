"""``lta turbulence``: how well the closed loop holds the tethers taut in turbulent wind.

For each mean wind speed, one lockstep run (plant and firmware in this process, noisy
sensors, no faults) of Dryden turbulence at ``--scale`` around a steady mean, from the trim
at 150 m and 5 deg. Per wind speed it reports the fraction of time some tether is slack
(true tension below 50 N), the 1st percentile and minimum of the smallest true tension,
the largest tension, the RMS altitude and pitch errors and how often the tension failsafes
fired. The table goes to ``turbulence.md``/``.csv``/``.json`` and a plot to
``turbulence.png``; each run's logs stay in its own folder.

This is the measure of a controller's turbulence rejection (the soak's weakness), so two
gain sets can be compared on the same seeds: ``--gains A.parm`` against the default design.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from plant_sim.scenario import load_scenario, write_scenario
from tools.cli_args import PARAMS_HELP, UsageError, checked_param_files
from tools.design.schedule_builder import DEFAULT_WINDS
from tools.experiments.run_metrics import SLACK_TENSION_N, read_truth
from tools.json_out import json_ready
from tools.rig.closed_loop import run_in_process

SETPOINT = (150.0, 5.0)  # m, deg
_REPO = Path(__file__).resolve().parents[2]
_LAYERS = _REPO / "tools" / "experiments" / "results" / "turbulence"
#: the envelope's kept configuration (results/turbulence/envelope/README.md): the law's
#: gains and its parameter layers, in the order they are loaded; ``make soak``'s SOAK_ARGS
#: fly them (checked: ``tests/experiments/test_bench_kept_layers_are_the_soaks.py``), and so
#: do ``lta bench loop`` and the fault-table tests. The gains are the multi-model lateral
#: loop's (``lqi-split-mm``, v4 of results/campaign/README.md): ``lqi-split``'s longitudinal
#: loop, and a lateral row with which these layers lose 1 of the example campaign's 99
#: benign vehicles, against 30 with ``lqi-split``'s
KEPT_GAINS = _REPO / "tools" / "design" / "results" / "compare" / "gains" / "lqi-split-mm.parm"
KEPT_LAYERS = tuple(
    _LAYERS / name
    for name in ("tg_frac08.parm", "wind_ff.parm", "ceiling_hw7.parm", "stall_guard.parm",
                 "tg_plan.parm", "tg_tens_tc05.parm")
)  # fmt: skip
KEPT_PITCH = 7.0  # deg, the set-point the kept configuration flies the envelope at
DEPARTED_ALT_M = 50.0  # m from the set-point: lost (lta compare-designs uses these too)
DEPARTED_ROLL_DEG = 45.0  # deg: lost


def turbulence_scenario(wind: float, scale: float, minutes: float, seed: int,
                        pitch: float = SETPOINT[1], vehicle: str | None = None,
                        preview: float = 0.0) -> dict:  # fmt: skip
    """One flight's scenario: from the trim at 150 m and ``pitch`` (deg), held there, of
    ``vehicle`` (a vehicle file, made absolute; None: the default vehicle); with
    ``preview`` > 0 s, the anemometer a preview sensor of that lead (``[sensors]
    wind_preview``)."""
    sensors = {"noise": True}
    if preview > 0.0:
        sensors["wind_preview"] = float(preview)
    return {
        "run": {"duration": minutes * 60.0, "seed": int(seed), "control_rate": 100.0},
        "vehicle": {"file": str(Path(vehicle).resolve()) if vehicle else ""},
        "initial": {"altitude": SETPOINT[0], "pitch": float(pitch), "roll": 0.0},
        "wind": {"mean_speed": wind, "reference_height": 150.0, "turbulence_scale": scale},
        "sensors": sensors,
    }


def tension_metrics(truth: dict, settle_s: float = 30.0, pitch: float = SETPOINT[1]) -> dict:
    """Slack fraction, tension percentiles and output errors (pitch against ``pitch``, deg)
    after the first settle_s."""
    keep = truth["t_s"] >= settle_s
    tens = np.array([truth[k][keep] for k in truth if k.startswith("tension_")])
    t_min = tens.min(axis=0)
    alt = -truth["z"][keep]
    theta = np.degrees(truth["theta"][keep])
    return {
        "slack_pct": 100.0 * float(np.mean(t_min < SLACK_TENSION_N)),
        "min_tension_p1_N": float(np.percentile(t_min, 1.0)),
        "min_tension_N": float(t_min.min()),
        "max_tension_N": float(tens.max()),
        "alt_rms_m": float(np.sqrt(np.mean((alt - SETPOINT[0]) ** 2))),
        "pitch_rms_deg": float(np.sqrt(np.mean((theta - pitch) ** 2))),
    }


def flight_metrics(truth: dict, speed_limit: float, settle_s: float = 30.0) -> dict:
    """Departure, largest roll and winch duty of a flight (after the first settle_s).

    Departed: the altitude left the set-point by more than :data:`DEPARTED_ALT_M` or the
    roll exceeded :data:`DEPARTED_ROLL_DEG` (``lta compare-designs``' definitions). Winch
    duty: mean |line speed| over the speed limit, all three winches; at limit: the share
    of time some command sits within 1 % of the speed limit.
    """
    keep = truth["t_s"] >= settle_s
    alt = -truth["z"][keep]
    roll = np.degrees(np.abs(truth["phi"][keep]))
    s = np.array([truth[k][keep] for k in ("s_fore", "s_aft_stbd", "s_aft_port")])
    u = np.array([truth[k][keep] for k in ("ucmd_fore", "ucmd_aft_stbd", "ucmd_aft_port")])
    return {
        "departed": bool(
            np.max(np.abs(alt - SETPOINT[0])) > DEPARTED_ALT_M or np.max(roll) > DEPARTED_ROLL_DEG
        ),
        "roll_max_deg": float(np.max(roll)),
        "winch_duty": float(np.mean(np.abs(s)) / speed_limit),
        "at_limit_pct": 100.0 * float(np.mean(np.any(np.abs(u) >= 0.99 * speed_limit, axis=0))),
    }


def run_dir_of(out_dir: Path, wind: float, seed: int, seeds) -> Path:
    """``wind_W`` for a single seed (as before), ``seed_S/wind_W`` for several."""
    base = out_dir if len(seeds) == 1 else out_dir / f"seed_{seed}"
    return base / f"wind_{wind:g}"


def fly_one(wind: float, seed: int, scale: float, minutes: float, run_dir: Path,
            gains: str | None, layers=(), pitch: float = SETPOINT[1],
            vehicle: str | None = None, preview: float = 0.0) -> dict:  # fmt: skip
    """One flight of ``vehicle`` (default: the default vehicle) at the pitch set-point
    ``pitch`` (deg): the scenario, the parameter layers (``gains`` and the scenario's rig
    calibration, then ``layers`` over them in order), the firmware in the loop; the row of
    figures (:func:`tension_metrics`, :func:`flight_metrics`, the failsafes). The ceiling
    the firmware applies follows its filtered wind, so in a gust above a mean wind near
    ``ENV_HW_FROM``-``ENV_HW_FULL`` it may hold the set-point below ``pitch`` for a while."""
    from firmware.parameters import read_layers, read_parm
    from tools.rig.hil import prepare_params

    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / "scenario.toml"
    write_scenario(path, turbulence_scenario(wind, scale, minutes, seed, pitch, vehicle, preview))
    sc = load_scenario(path)
    over = read_layers(list(layers), require=False)
    # a schedule in the layers replaces any designed one whole: none is designed then
    g, rig = prepare_params(sc, run_dir, gains, design=int(over.get("SCH_COUNT", 0)) <= 0)
    values = {**(read_parm(g) if g else {}), **read_parm(rig), **over}
    res = run_in_process(sc, values, run_dir, log_rate=20.0)
    hist = res["firmware"]["failsafes"]["history"]
    truth = read_truth(run_dir / "truth.csv")
    row = {"wind_mps": wind, "seed": int(seed), **tension_metrics(truth, pitch=pitch)}
    row.update(flight_metrics(truth, values.get("WNCH_SPD_MAX", 1.0)))
    row["tension_failsafes"] = sum(len(h) for n, h in hist.items() if n.startswith("tether "))
    row["other_failsafes"] = sorted(n for n in hist if not n.startswith("tether "))
    row["x_realtime"] = res["x_realtime"]
    # Each flight's row beside its logs: a sweep cut short can still be tabulated.
    (run_dir / "row.json").write_text(json.dumps(json_ready(row), indent=1))
    return row


def _fly_job(job: tuple) -> dict:
    return fly_one(*job)


def _exit_with_parent(parent_pid: int, poll_s: float = 1.0) -> None:
    """Pool worker initializer: the worker exits once the sweep that started it is gone.

    Why: a sweep killed from outside (SIGKILL, ``pkill``) cannot shut its pool down, and its
    spawned workers would fly the flights already queued to them for many minutes, on the
    cores the next run needs. A worker whose parent has died is re-parented, so its parent
    id changes."""
    import os
    import threading

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(3)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def run_sweep(winds, scale: float, minutes: float, seed: int, out_dir: Path,
              gains: str | None = None, progress=None, *, seeds=None, layers=(),
              workers: int = 1, pitch: float = SETPOINT[1],
              vehicle: str | None = None, preview: float = 0.0) -> list[dict]:  # fmt: skip
    """Fly every (wind, seed) of ``vehicle`` (a vehicle file; None: the default) at the
    pitch set-point ``pitch`` (deg); rows in (seed, wind) order.

    ``seeds`` (default ``[seed]``) are flown on the same parameters: ``gains`` (designed
    once, into ``out_dir/gains.parm``, when None and no layer holds a schedule) under the
    ``layers`` (``--params`` files). ``workers`` > 1 flies that many at once, each flight in
    its own process (the trajectory does not depend on it). ``preview`` > 0: the anemometer
    reads the wind that many seconds ahead (:func:`turbulence_scenario`). ``progress(i, n,
    row)`` after each flight.
    """
    from firmware.parameters import read_layers, write_parm
    from tools.design.schedule_builder import build_schedule, schedule_params

    seeds = [int(seed)] if seeds is None else [int(s) for s in seeds]
    out_dir.mkdir(parents=True, exist_ok=True)
    layers = [str(p) for p in layers]
    if gains is None and int(read_layers(layers, require=False).get("SCH_COUNT", 0)) <= 0:
        from plant_sim.vehicle import load_vehicle

        # Design once, fly every wind and seed with it.
        print("  designing the gain schedule (trim + LQR + PI at each wind speed) ...",
              file=sys.stderr, flush=True)  # fmt: skip
        sc = load_scenario(_scenario_file(out_dir, winds[0], scale, minutes, seeds[0], vehicle))
        gains = str(out_dir / "gains.parm")
        write_parm(Path(gains), schedule_params(build_schedule(load_vehicle(sc.vehicle_file))),
                   "gain schedule made by lta turbulence")  # fmt: skip
    jobs = [(float(w), s, scale, minutes, run_dir_of(out_dir, w, s, seeds), gains, layers,
             float(pitch), vehicle, float(preview)) for s in seeds for w in winds]  # fmt: skip
    rows: list[dict | None] = [None] * len(jobs)
    if workers <= 1 or len(jobs) == 1:
        for i, job in enumerate(jobs):
            rows[i] = fly_one(*job)
            if progress:
                progress(i + 1, len(jobs), rows[i])
    else:
        import concurrent.futures as cf
        import multiprocessing as mp
        import os

        # spawn: a clean interpreter per worker (no forked locks or open logs)
        with cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                                    initializer=_exit_with_parent,
                                    initargs=(os.getpid(),)) as pool:  # fmt: skip
            futures = {pool.submit(_fly_job, job): i for i, job in enumerate(jobs)}
            for k, fut in enumerate(cf.as_completed(futures), 1):
                i = futures[fut]
                rows[i] = fut.result()
                if progress:
                    progress(k, len(jobs), rows[i])
    return rows  # type: ignore[return-value]


def _scenario_file(out_dir: Path, wind, scale, minutes, seed, vehicle=None) -> Path:
    path = out_dir / "scenario_design.toml"
    write_scenario(path, turbulence_scenario(wind, scale, minutes, seed, vehicle=vehicle))
    return path


def summarise(rows: list[dict]) -> list[dict]:
    """One row per wind over the seeds: slack worst and mean, departures counted, RMS
    errors, duty and at-limit means, the peak tension and the smallest tension the
    largest over the seeds."""
    out = []
    for w in sorted({r["wind_mps"] for r in rows}):
        rs = [r for r in rows if r["wind_mps"] == w]
        out.append({
            "wind_mps": w,
            "seeds": len(rs),
            "slack_pct_worst": max(r["slack_pct"] for r in rs),
            "slack_pct_mean": float(np.mean([r["slack_pct"] for r in rs])),
            "departed": sum(bool(r["departed"]) for r in rs),
            "alt_rms_m": float(np.mean([r["alt_rms_m"] for r in rs])),
            "pitch_rms_deg": float(np.mean([r["pitch_rms_deg"] for r in rs])),
            "roll_max_deg": max(r["roll_max_deg"] for r in rs),
            "winch_duty": float(np.mean([r["winch_duty"] for r in rs])),
            "at_limit_pct": float(np.mean([r["at_limit_pct"] for r in rs])),
            "max_tension_N": max(r["max_tension_N"] for r in rs),
            "min_tension_p1_N": min(r["min_tension_p1_N"] for r in rs),
            "tension_failsafes": sum(r["tension_failsafes"] for r in rs),
        })  # fmt: skip
    return out


COLUMNS = ("wind_mps", "seed", "slack_pct", "min_tension_p1_N", "min_tension_N",
           "max_tension_N", "alt_rms_m", "pitch_rms_deg", "departed", "roll_max_deg",
           "winch_duty", "at_limit_pct", "tension_failsafes")  # fmt: skip
SUMMARY_COLUMNS = ("wind_mps", "seeds", "slack_pct_worst", "slack_pct_mean", "departed",
                   "alt_rms_m", "pitch_rms_deg", "roll_max_deg", "winch_duty", "at_limit_pct",
                   "max_tension_N", "min_tension_p1_N", "tension_failsafes")  # fmt: skip


def _cell(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def markdown_table(rows: list[dict], columns) -> str:
    head = "| " + " | ".join(columns) + " |\n|" + "---|" * len(columns) + "\n"
    return head + "".join("| " + " | ".join(_cell(r[c]) for c in columns) + " |\n" for r in rows)


def format_table(rows: list[dict]) -> str:
    text = markdown_table(rows, COLUMNS)
    if len({r["seed"] for r in rows}) > 1:
        text += "\nper wind over the seeds:\n\n" + markdown_table(summarise(rows), SUMMARY_COLUMNS)
    mean = np.mean([r["slack_pct"] for r in rows])
    return text + f"\nmean slack over the flights: {mean:.2f} %\n"


def write_report(rows: list[dict], out_dir: Path, title: str, command: str | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = f"\nMade by `{command}`\n" if command else ""
    (out_dir / "turbulence.md").write_text(f"# {title}\n\n" + format_table(rows) + made)
    (out_dir / "turbulence.json").write_text(json.dumps(json_ready(
        {"title": title, "command": command, "runs": rows, "winds": summarise(rows)}),
        indent=1))  # fmt: skip
    with open(out_dir / "turbulence.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        wr.writeheader()
        wr.writerows(rows)
    summ = summarise(rows)
    w = [r["wind_mps"] for r in summ]
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    ax[0].plot(w, [r["slack_pct_worst"] for r in summ], "o-", label="worst seed")
    ax[0].plot(w, [r["slack_pct_mean"] for r in summ], "x--", label="mean")
    ax[0].set_ylabel("a tether slack (% of time)")
    ax[0].legend()
    ax[1].plot(w, [r["min_tension_p1_N"] for r in summ], "o-", label="smallest tension, p1")
    ax[1].plot(w, [r["max_tension_N"] for r in summ], "x--", label="largest tension")
    ax[1].set_yscale("symlog", linthresh=100.0)
    ax[1].set_ylabel("N")
    ax[1].legend()
    ax[2].plot(w, [r["alt_rms_m"] for r in summ], "o-", label="altitude RMS (m)")
    ax[2].plot(w, [r["pitch_rms_deg"] for r in summ], "s-", label="pitch RMS (deg)")
    ax[2].legend()
    ax[2].set_xlabel("mean wind at 150 m (m/s)")
    ax[0].set_title(title)
    fig.tight_layout()
    fig.savefig(out_dir / "turbulence.png", dpi=100)
    plt.close(fig)


def _parse_list(text: str, kind, what: str):
    try:
        return [kind(x) for x in text.replace(" ", "").split(",") if x != ""]
    except ValueError:
        raise UsageError(f"{what} {text!r}: expected a comma-separated list") from None


def pitch_above_ceiling(pitch: float, winds, layers=()) -> str | None:
    """Why a pitch set-point (deg) cannot be flown at every wind of a sweep, or None: it
    must lie within [ENV_PITCH_MIN, the firmware's pitch ceiling at the wind]
    (:func:`firmware.flight_controller.pitch_ceiling`, under the parameter ``layers``):
    above it the firmware would ramp the set-point down, and the flight would not be the
    one asked for."""
    from firmware.flight_controller import pitch_ceiling
    from firmware.parameters import ParamStore, read_layers

    p = ParamStore()  # the firmware's defaults, the layers over them (checked as it checks)
    p.update(read_layers(list(layers), require=False))
    if not math.isfinite(pitch) or pitch < p["ENV_PITCH_MIN"]:
        return f"expected a pitch in degrees of at least ENV_PITCH_MIN ({p['ENV_PITCH_MIN']:g})"
    for w in winds:
        top = math.degrees(pitch_ceiling(p, float(w)))
        if pitch > top + 1e-9:
            return (f"above the firmware's pitch ceiling at {w:g} m/s ({top:.2f} deg: "
                    "ENV_PITCH_MAX, ENV_PITCH_HW, ENV_HW_FROM, ENV_HW_FULL); fly lower or "
                    "raise the ceiling with a --params layer")  # fmt: skip
    return None


def _handler(args) -> int:
    if args.compare:
        return _compare_handler(args)
    layers = checked_param_files(args)  # refused before anything starts
    out = Path(args.out)
    t0 = time.perf_counter()

    def progress(i, n, row):
        el = time.perf_counter() - t0
        print(f"  [{i}/{n}] {row['wind_mps']:g} m/s seed {row['seed']}: slack "
              f"{row['slack_pct']:.2f} %, min tension p1 {row['min_tension_p1_N']:.0f} N, "
              f"departed {_cell(row['departed'])} ({el:.0f} s, about "
              f"{el / i * (n - i):.0f} s to go)", file=sys.stderr, flush=True)  # fmt: skip

    winds = DEFAULT_WINDS
    if args.winds:
        try:
            winds = [float(x) for x in args.winds.split(",")]
        except ValueError:
            winds = [math.nan]
        bad = [w for w in winds if not (math.isfinite(w) and 0.0 < w <= 40.0)]
        if bad:
            print(f"lta turbulence: --winds {args.winds!r}: expected comma-separated wind "
                  "speeds in (0, 40] m/s", file=sys.stderr)  # fmt: skip
            return 2
    if args.vehicle:  # a bad vehicle file is refused before anything starts
        from plant_sim.vehicle import load_vehicle

        vehicle_name = load_vehicle(args.vehicle).name
    above = pitch_above_ceiling(args.pitch, winds, layers)
    if above:
        print(f"lta turbulence: --pitch {args.pitch:g}: {above}", file=sys.stderr)
        return 2
    seeds = [args.seed] if args.seeds is None else _parse_list(args.seeds, int, "--seeds")
    if not seeds:
        raise UsageError("--seeds: no seed given")
    if args.workers < 1:
        raise UsageError(f"--workers {args.workers}: expected 1 or more")
    if not (math.isfinite(args.wind_preview) and 0.0 <= args.wind_preview <= 30.0):
        raise UsageError(f"--wind-preview {args.wind_preview:g}: expected 0 to 30 s")
    command = _command_line()
    if command:  # at the start: a sweep cut short still says how it was made
        out.mkdir(parents=True, exist_ok=True)
        (out / "command.txt").write_text(command + "\n")
    rows = run_sweep(winds, args.scale, args.minutes, seeds[0], out, args.gains, progress,
                     seeds=seeds, layers=layers, workers=args.workers, pitch=args.pitch,
                     vehicle=args.vehicle, preview=args.wind_preview)  # fmt: skip
    seed_text = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {','.join(map(str, seeds))}"
    title = f"turbulence scale {args.scale:g}, {args.minutes:g} min per wind, {seed_text}"
    if args.pitch != SETPOINT[1]:
        title += f", pitch {args.pitch:g} deg"
    if args.vehicle:
        title += f", vehicle {vehicle_name}"
    if args.wind_preview > 0:
        title += f", anemometer {args.wind_preview:g} s ahead"
    if layers:
        title += f", --params {' '.join(Path(p).name for p in layers)}"
    write_report(rows, out, title, command)
    print(format_table(rows))
    print(f"written: {out / 'turbulence.md'}, turbulence.csv, turbulence.json, turbulence.png")
    return 0


def _command_line() -> str | None:
    """The command as typed (``lta turbulence ...``), for the report; None when called
    from Python rather than the command line."""
    if sys.argv[1:2] != ["turbulence"]:
        return None
    return "lta turbulence " + " ".join(sys.argv[2:])


SLACK_TARGET_PCT = 1.0  # %, the target: some tether slack at most this share of time


def read_sweep(directory: Path) -> dict:
    """An earlier ``lta turbulence --out DIR``'s ``turbulence.json`` (with its per-wind
    summary), or UsageError naming what is missing."""
    path = Path(directory) / "turbulence.json"
    rows = sorted(Path(directory).glob("**/row.json"))
    if not path.exists() and rows:  # a sweep still flying, or cut short: its flights so far
        runs = [json.loads(r.read_text()) for r in rows]
        cmd = Path(directory) / "command.txt"
        return {"title": f"{directory} ({len(runs)} flights so far)", "runs": runs,
                "command": cmd.read_text().strip() if cmd.exists() else None,
                "winds": summarise(runs)}  # fmt: skip
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UsageError(f"--compare: cannot read {path} ({exc})") from None
    if isinstance(data, list):  # written before the per-wind summary
        data = {"title": str(directory), "command": None, "runs": data, "winds": None}
    for r in data["runs"]:
        r.setdefault("seed", 0)
    if not data.get("winds"):
        data["winds"] = summarise(data["runs"]) if "departed" in data["runs"][0] else None
    if data["winds"] is None:
        raise UsageError(f"--compare: {path} has no departure figures (made by an older lta)")
    return data


def comparison(sweeps: dict[str, dict]) -> tuple[list[dict], list[dict]]:
    """(rows, verdicts): per wind, each label's figures side by side; per label, the winds
    where the slack target holds and the departures."""
    rows = []
    winds = sorted({w["wind_mps"] for s in sweeps.values() for w in s["winds"]})
    for wind in winds:
        row = {"wind_mps": wind}
        for label, s in sweeps.items():
            w = next((x for x in s["winds"] if x["wind_mps"] == wind), None)
            row[label] = w
        rows.append(row)
    verdicts = []
    for label, s in sweeps.items():
        ws = s["winds"]
        verdicts.append({
            "label": label,
            "seeds": max(w["seeds"] for w in ws),
            "slack_ok_winds": [w["wind_mps"] for w in ws
                               if w["slack_pct_worst"] <= SLACK_TARGET_PCT],
            "slack_failed_winds": [w["wind_mps"] for w in ws
                                   if w["slack_pct_worst"] > SLACK_TARGET_PCT],
            "departures": sum(w["departed"] for w in ws),
            "worst_slack_pct": max(w["slack_pct_worst"] for w in ws),
        })  # fmt: skip
    return rows, verdicts


def format_comparison(sweeps: dict[str, dict]) -> str:
    rows, verdicts = comparison(sweeps)
    labels = list(sweeps)
    cols = ("slack % worst seed", "departed", "RMS alt m", "RMS pitch deg", "winch duty",
            "at limit %", "peak tension kN")  # fmt: skip
    head = "| wind m/s | " + " | ".join(f"{c} ({lab})" for c in cols for lab in labels) + " |\n"
    head += "|---|" + "---|" * (len(cols) * len(labels)) + "\n"

    def cells(w, c):
        if w is None:
            return "-"
        return {
            "slack % worst seed": f"{w['slack_pct_worst']:.2f}",
            "departed": f"{w['departed']}/{w['seeds']}",
            "RMS alt m": f"{w['alt_rms_m']:.2f}",
            "RMS pitch deg": f"{w['pitch_rms_deg']:.2f}",
            "winch duty": f"{w['winch_duty']:.2f}",
            "at limit %": f"{w['at_limit_pct']:.1f}",
            "peak tension kN": f"{w['max_tension_N'] / 1000:.1f}",
        }[c]

    body = "".join(
        f"| {r['wind_mps']:g} | " + " | ".join(cells(r[lab], c) for c in cols for lab in labels)
        + " |\n" for r in rows
    )  # fmt: skip
    text = head + body + "\n"
    for v in verdicts:
        text += (f"* **{v['label']}**: slack <= {SLACK_TARGET_PCT:g} % (worst of {v['seeds']} "
                 f"seeds) at {', '.join(f'{w:g}' for w in v['slack_ok_winds']) or 'no wind'}; "
                 f"above it at {', '.join(f'{w:g}' for w in v['slack_failed_winds']) or 'none'}"
                 f" (worst {v['worst_slack_pct']:.2f} %); departures "
                 f"{v['departures']}\n")  # fmt: skip
    for lab, s in sweeps.items():
        if s.get("command"):
            text += f"\n{lab}: made by `{s['command']}`"
    return text + "\n"


def plot_comparison(sweeps: dict[str, dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(4, 1, figsize=(7, 10), sharex=True)
    for lab, s in sweeps.items():
        ws = s["winds"]
        w = [x["wind_mps"] for x in ws]
        ax[0].plot(w, [max(x["slack_pct_worst"], 1e-3) for x in ws], "o-", label=lab)
        ax[1].plot(w, [x["alt_rms_m"] for x in ws], "o-", label=lab)
        ax[2].plot(w, [x["pitch_rms_deg"] for x in ws], "o-", label=lab)
        ax[3].plot(w, [x["max_tension_N"] / 1000 for x in ws], "o-", label=lab)
        dep = [x["wind_mps"] for x in ws if x["departed"]]
        if dep:
            ax[0].plot(dep, [100.0] * len(dep), "kx", ms=10)
    ax[0].axhline(SLACK_TARGET_PCT, color="r", ls=":", label="target")
    ax[0].set_yscale("log")
    ax[0].set_ylabel("slack % (worst seed)\nx: departed")
    ax[1].set_ylabel("RMS altitude error m")
    ax[2].set_ylabel("RMS pitch error deg")
    ax[3].set_ylabel("peak tension kN")
    ax[0].legend()
    ax[3].set_xlabel("mean wind at 150 m (m/s)")
    ax[0].set_title("lta turbulence: " + " vs ".join(sweeps))
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _compare_handler(args) -> int:
    sweeps = {}
    for item in args.compare:
        label, sep, directory = item.partition("=")
        if not sep or not label or not directory:
            raise UsageError(f"--compare {item!r}: expected LABEL=DIR")
        sweeps[label] = read_sweep(Path(directory))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = _command_line()
    text = "# lta turbulence compared: " + " vs ".join(sweeps) + "\n\n" + format_comparison(sweeps)
    if command:
        text += f"\nTable made by `{command}`\n"
    (out / "comparison.md").write_text(text + "\n![comparison](comparison.png)\n")
    rows, verdicts = comparison(sweeps)
    (out / "comparison.json").write_text(json.dumps(json_ready(
        {"rows": rows, "verdicts": verdicts, "commands": {k: s.get("command")
                                                          for k, s in sweeps.items()}}),
        indent=1))  # fmt: skip
    plot_comparison(sweeps, out / "comparison.png")
    print(text)
    return 0


def add_parser(subparsers):
    p = subparsers.add_parser(
        "turbulence", help="tether slack and output errors in turbulence, per wind speed",
        description=__doc__.splitlines()[0],
    )  # fmt: skip
    p.add_argument("--out", required=True)
    p.add_argument("--winds", default=None, help="comma-separated mean wind speeds, m/s")
    p.add_argument("--scale", type=float, default=1.0, help="Dryden turbulence scale")
    p.add_argument("--minutes", type=float, default=10.0, help="simulated minutes per wind")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--pitch", type=float, default=SETPOINT[1],
                   help=f"pitch set-point, deg (default {SETPOINT[1]:g}; within the firmware's "
                   "pitch ceiling at every wind)")  # fmt: skip
    p.add_argument("--vehicle", default=None,
                   help="vehicle TOML file (default: the default vehicle, bat35); --gains or "
                   "the --params schedule must be made for it")  # fmt: skip
    p.add_argument("--seeds", default=None, help="comma-separated seeds (over --seed)")
    p.add_argument("--wind-preview", type=float, default=0.0, metavar="S",
                   help="the anemometer reads the wind the shroud meets S s later (a preview "
                   "sensor such as a lidar; default 0: the wind now)")  # fmt: skip
    p.add_argument("--gains", default=None, help="gain schedule .parm (default: designed)")
    p.add_argument("--params", action="append", default=None,
                   help=PARAMS_HELP + " (over the gains and each flight's rig.parm; e.g. a "
                   "TG_ENABLE 1 layer)")  # fmt: skip
    p.add_argument("--workers", type=int, default=1, help="flights at once, one process each")
    p.add_argument("--compare", nargs="+", default=None, metavar="LABEL=DIR",
                   help="no flight: tabulate earlier --out directories side by side "
                   "(e.g. off=out/t_off on=out/t_on) into --out")  # fmt: skip
    p.set_defaults(func=_handler)
    return p
