"""``lta gs``: the ground station on the command line.

Every command that asks the vehicle something prints the vehicle's answer (accepted;
denied, unsupported or refused and the vehicle's reason; timed out) and exits with
0 accepted, 1 denied / refused / unsupported / failed, 3 timed out (no heartbeat or no
answer), 2 a usage or file error. ``python -m groundstation`` is the same command.

Connection: ``--connect udpin:127.0.0.1:14550`` (default: listen where the firmware sends)
or ``udpout:127.0.0.1:PORT`` (a firmware started with ``--mavlink udpin:127.0.0.1:PORT``,
which answers every ground station that sends to it: several can be connected at once);
loopback only. ``--source-system`` is this ground station's system id (255).
``--signing-key-file`` signs everything sent and accepts only signed telemetry.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import math
import os
import sys
import time
from pathlib import Path

from .vehicle import (
    DEFAULT_URL,
    EXIT_DENIED,
    EXIT_TIMEOUT,
    EXIT_USAGE,
    MODES,
    Answer,
    GroundStationError,
    Vehicle,
    command_id,
    format_value,
    read_key,
    same_float32,
)


class _OneLineParser(argparse.ArgumentParser):
    def error(self, message: str):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_USAGE)


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def _mode_name(text: str) -> str:
    if text.upper() in MODES or text.isdigit():
        return text.upper()
    raise argparse.ArgumentTypeError(f"unknown mode {text!r}: expected one of {', '.join(MODES)}")


def _system_id(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a system id 1..255, got {text!r}") from None
    if not 1 <= v <= 255:
        raise argparse.ArgumentTypeError(f"expected a system id 1..255, got {text!r}")
    return v


def _positive(text: str) -> float:
    v = _finite(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return v


# ---------------------------------------------------------------------- plumbing
def _open(args, tlog=None) -> Vehicle:
    key = read_key(args.signing_key_file) if args.signing_key_file else None
    return Vehicle(
        args.connect,
        sysid=args.sysid,
        source_system=args.source_system,
        signing_key=key,
        tlog=tlog,
        answer_timeout=args.answer_timeout,
        attempts=args.attempts,
    )


def _err(args, text: str) -> None:
    sys.stderr.write(f"lta gs {args.gs_command}: {text}\n")


def _session(fn):
    """Run ``fn(vehicle, args) -> int`` on a connected vehicle; errors become exit codes."""

    def handler(args) -> int:
        try:
            tlog = getattr(args, "tlog", None) or getattr(args, "record_file", None)
            with _open(args, tlog) as v:
                v.connect(args.timeout)
                return int(fn(v, args) or 0)
        except GroundStationError as exc:
            _err(args, f"error: {exc}")
            return EXIT_USAGE
        except TimeoutError as exc:
            _err(args, f"timed out: {exc}")
            return EXIT_TIMEOUT
        except KeyboardInterrupt:
            return 0

    return handler


def _report(answer: Answer) -> int:
    print(answer)
    return answer.exit_status


# ---------------------------------------------------------------------- commands
def _status(v: Vehicle, args) -> int:
    from .watch import render

    # every stream the snapshot shows, once (they are sent in different ticks of the
    # vehicle's: SYS_STATUS in does not mean the named values are), and the set-point and
    # target values themselves: one NAMED_VALUE_FLOAT is not all of them (a rig slowed by
    # load sent a status with the 2 Hz target not yet heard)
    shown = ("SYS_STATUS", "ATTITUDE", "NAMED_VALUE_FLOAT")
    named = ("SP_ALT", "TGT_ALT")
    v.wait(lambda: all(v.tm.get(kind) is not None for kind in shown)
           and all(n in v.named_values for n in named), 3.0)  # fmt: skip
    v.pump(0.3)
    snap = v.snapshot()
    print(json.dumps(snap, indent=2) if args.json else render(snap))
    return 0


def _watch(v: Vehicle, args) -> int:
    from .watch import render

    tty = sys.stdout.isatty()
    n = 0
    hist = []
    period = 1.0 / args.rate
    while args.count is None or n < args.count:
        t_end = time.monotonic() + period
        while time.monotonic() < t_end:
            v.pump(max(0.0, min(0.05, t_end - time.monotonic())))
        now = time.monotonic()
        hist = [(w, s) for w, s in hist if now - w < 2.0] + [(now, v.vehicle_s)]
        rate = None
        if len(hist) > 1 and hist[0][1] is not None and hist[-1][1] is not None:
            dw = hist[-1][0] - hist[0][0]
            rate = (hist[-1][1] - hist[0][1]) / dw if dw > 0 else None
        text = render(v.snapshot(), rate=rate)
        if tty:
            sys.stdout.write("\x1b[H\x1b[2J" + text + "\n")
        else:
            sys.stdout.write(text + "\n" + "-" * 60 + "\n")
        sys.stdout.flush()
        n += 1
    return 0


def _arm(v, args):
    return _report(v.arm())


def _disarm(v, args):
    return _report(v.disarm())


def _mode(v, args):
    return _report(v.set_mode(args.name))


def _setpoint(v, args):
    return _report(v.setpoint(args.altitude, args.pitch, args.roll))


def _winch(v, args):
    return _report(v.winch(args.n, None if args.relax else args.rate))


def _interval(v, args):
    return _report(v.message_interval(args.message, args.rate_hz))


def _request(v, args):
    return _report(v.request_message(args.message))


def _command(v, args):
    return _report(v.command(command_id(args.cmd), args.params, component=args.component))


def _param_list(v, args):
    a = v.param_list(args.list_timeout)
    if not a.ok:
        return _report(a)
    values = {k: val for k, val in a.values.items() if fnmatch.fnmatch(k, args.pattern.upper())}
    if args.json:
        print(json.dumps(values, indent=2))
    else:
        for k, val in values.items():
            print(f"{k} {format_value(val)}")
    return 0


def _param_get(v, args):
    a = v.param_get(args.name)
    if a.ok:
        print(f"{args.name.upper()} {format_value(a.value)}")
        return 0
    return _report(a)


def _param_set(v, args):
    return _report(v.param_set(args.name, args.value))


def read_parm_file(path: str | Path) -> dict[str, float]:
    """``NAME VALUE`` lines (comma or blanks; ``#`` comments), as MAVProxy writes them."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise GroundStationError(f"{path}: cannot read ({exc})") from None
    out = {}
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 2:
            raise GroundStationError(f"{path}:{lineno}: expected 'NAME VALUE', got {raw.strip()!r}")
        try:
            out[parts[0].upper()] = float(parts[1])
        except ValueError:
            raise GroundStationError(f"{path}:{lineno}: {parts[0]}: not a number") from None
    return out


def _param_load(v, args):
    wanted = read_parm_file(args.file)
    a = v.param_list(args.list_timeout)
    if not a.ok:
        return _report(a)
    have = a.values
    status = 0
    n_set = n_same = n_bad = 0
    for name, value in wanted.items():
        if name not in have:
            print(f"{name}: no such parameter on the vehicle")
            n_bad += 1
            status = max(status, EXIT_DENIED)
            continue
        if same_float32(have[name], value):
            n_same += 1
            continue
        ans = v.param_set(name, value)
        if ans.ok:
            n_set += 1
        else:
            print(ans)
            n_bad += 1
            status = max(status, ans.exit_status)
    print(f"param load {args.file}: {n_set} set, {n_same} unchanged, {n_bad} not accepted")
    return status


def _param_save(v, args):
    a = v.param_list(args.list_timeout)
    if not a.ok:
        return _report(a)
    path = Path(args.file)
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w") as f:
        f.write(f"# parameters of system {args.sysid}, saved by lta gs\n")
        for k, val in a.values.items():
            f.write(f"{k} {format_value(val)}\n")
    os.replace(tmp, path)
    print(f"param save: {len(a.values)} parameters written to {path}")
    return 0


def _record(v, args):
    t_wall = time.monotonic()
    start = v.vehicle_s
    print(f"recording to {args.record_file} (Ctrl-C stops)", flush=True)
    try:
        while True:
            v.pump(0.1)
            if args.duration is not None and v.vehicle_s is not None and start is not None:
                if v.vehicle_s - start >= args.duration:
                    break
            if args.wall_timeout is not None and time.monotonic() - t_wall >= args.wall_timeout:
                break
    except KeyboardInterrupt:
        pass
    n = v.tlog.count if v.tlog else 0
    span = (v.vehicle_s or 0.0) - (start or 0.0)
    print(f"record: {n} messages, {span:.1f} s of vehicle time, in {args.record_file}")
    return 0


def _plot(args) -> int:
    from .plot import plot_tlog

    try:
        summary = plot_tlog(args.file, args.out, sysid=args.sysid)
    except GroundStationError as exc:
        _err(args, f"error: {exc}")
        return EXIT_USAGE
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        f = summary["final"]
        span = summary["vehicle_time_s"] or [0, 0]
        print(f"plot: {args.file}: {span[0]:.1f} .. {span[1]:.1f} s of vehicle time")
        if f.get("altitude_error_m") is not None:
            print(
                f"  final altitude {f['altitude_m']:.2f} m, target {f['altitude_target_m']:.2f} m"
            )
        if f.get("pitch_error_deg") is not None:
            print(f"  final pitch {f['pitch_deg']:.2f} deg, target {f['pitch_target_deg']:.2f} deg")
        for p in summary["files"]:
            print(f"  wrote {p}")
    return 0


def _run(v, args):
    from .script import load_script, run_script

    script = load_script(args.script)
    now = "not yet known" if v.vehicle_s is None else f"{v.vehicle_s:.2f} s"
    print(f"run {args.script}: {len(script.steps)} steps; the vehicle's time: {now}")
    result = run_script(
        v,
        script,
        relative=True if args.relative else None,
        keep_going=args.keep_going,
        stall_timeout=args.stall_timeout,
    )
    if args.tlog:
        print(f"  tlog: {args.tlog} ({v.tlog.count if v.tlog else 0} messages)")
    v.close()
    if args.plot and args.tlog:
        from .plot import plot_tlog

        for p in plot_tlog(args.tlog, args.plot, sysid=args.sysid)["files"]:
            print(f"  wrote {p}")
    n_ok = sum(r.as_expected for r in result.results)
    print(f"run: {n_ok} of {len(script.steps)} steps answered as expected")
    if result.ok:
        return 0
    if any(r.answer.outcome == "timed out" for r in result.results) or not result.completed:
        if result.error and "stood still" in result.error:
            return EXIT_TIMEOUT
    return EXIT_DENIED


def _run_script_handler(args) -> int:
    # Checked before connecting: a bad script is a usage error, not a session.
    from .script import load_script

    try:
        load_script(args.script)
    except GroundStationError as exc:
        _err(args, f"error: {exc}")
        return EXIT_USAGE
    return _session(_run)(args)


# ---------------------------------------------------------------------- parsers
def _common() -> argparse.ArgumentParser:
    c = argparse.ArgumentParser(add_help=False)
    c.add_argument("--connect", default=DEFAULT_URL, help="MAVLink URL (default %(default)s)")
    c.add_argument("--sysid", type=int, default=1, help="the vehicle's system id (default 1)")
    c.add_argument(
        "--source-system",
        type=_system_id,
        default=255,
        help="this ground station's system id (default 255)",
    )
    c.add_argument("--signing-key-file", default=None, help="MAVLink 2 signing key file")
    c.add_argument(
        "--timeout", type=_positive, default=10.0, help="s to wait for a heartbeat (default 10)"
    )
    c.add_argument(
        "--answer-timeout", type=_positive, default=1.5, help="s to wait for each answer (1.5)"
    )
    c.add_argument("--attempts", type=int, default=3, help="times a request is sent (3)")
    return c


def add_subcommands(parser: argparse.ArgumentParser) -> None:
    """The ``gs`` sub-subcommands on ``parser``."""
    common = _common()
    sub = parser.add_subparsers(dest="gs_command", required=True, metavar="COMMAND")

    def leaf(name, fn, help_text, session=True):
        p = sub.add_parser(name, parents=[common], help=help_text, description=help_text)
        p.set_defaults(func=_session(fn) if session else fn)
        return p

    p = leaf("status", _status, "the vehicle's state, once")
    p.add_argument("--json", action="store_true")
    p = leaf("watch", _watch, "a live view: mode, attitude, set-points, winches, link, load")
    p.add_argument("--rate", type=_positive, default=4.0, help="refreshes a second (default 4)")
    p.add_argument("--count", type=int, default=None, help="stop after N refreshes")
    leaf("arm", _arm, "arm (MAV_CMD_COMPONENT_ARM_DISARM 1)")
    leaf("disarm", _disarm, "disarm (MAV_CMD_COMPONENT_ARM_DISARM 0)")
    p = leaf("mode", _mode, f"set the mode ({', '.join(MODES)}; MAV_CMD_DO_SET_MODE)")
    p.add_argument("name", type=_mode_name, help="mode name or number")
    p = leaf("setpoint", _setpoint, "altitude / pitch / roll set-points (ramped by the vehicle)")
    p.add_argument("--altitude", type=_finite, default=None, help="m above the base station")
    p.add_argument("--pitch", type=_finite, default=None, help="deg")
    p.add_argument("--roll", type=_finite, default=None, help="deg")
    p = leaf("winch", _winch, "manual winch rate (MANUAL mode; MAV_CMD_DO_WINCH)")
    p.add_argument("n", type=int, choices=(1, 2, 3), help="winch 1 fore, 2 aft stbd, 3 aft port")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--rate", type=_finite, help="line speed, m/s (+ pays out)")
    g.add_argument("--relax", action="store_true", help="rate 0")
    p = leaf("interval", _interval, "telemetry rate of a message (MAV_CMD_SET_MESSAGE_INTERVAL)")
    p.add_argument("message", help="message name (ATTITUDE) or id")
    p.add_argument("rate_hz", type=_finite, help="Hz of vehicle time (0: default, -1: off)")
    p = leaf("request", _request, "ask for one message (MAV_CMD_REQUEST_MESSAGE)")
    p.add_argument("message", help="message name (AUTOPILOT_VERSION) or id")
    p = leaf("command", _command, "any COMMAND_LONG (name like NAV_TAKEOFF, or number)")
    p.add_argument("cmd")
    p.add_argument("params", type=float, nargs="*", help="param1 .. param7")
    p.add_argument("--component", type=int, default=None, help="target component (default 1)")

    pp = sub.add_parser("param", help="parameters: list | get | set | load | save")
    psub = pp.add_subparsers(dest="param_command", required=True, metavar="ACTION")

    def pleaf(name, fn, help_text):
        p = psub.add_parser(name, parents=[common], help=help_text, description=help_text)
        p.set_defaults(func=_session(fn), gs_command=f"param {name}")
        p.add_argument("--list-timeout", type=_positive, default=30.0, help=argparse.SUPPRESS)
        return p

    p = pleaf("list", _param_list, "every parameter (NAME VALUE)")
    p.add_argument("pattern", nargs="?", default="*", help="shell pattern, e.g. 'CTL_*'")
    p.add_argument("--json", action="store_true")
    p = pleaf("get", _param_get, "one parameter")
    p.add_argument("name")
    p = pleaf("set", _param_set, "set one parameter (refused outside its range)")
    p.add_argument("name")
    p.add_argument("value", type=_finite)
    p = pleaf("load", _param_load, "set the parameters of a .parm file that differ")
    p.add_argument("file")
    p = pleaf("save", _param_save, "write every parameter to a .parm file")
    p.add_argument("file")

    p = leaf("record", _record, "record the telemetry to a .tlog")
    p.add_argument("record_file", metavar="FILE.tlog")
    p.add_argument("--duration", type=_positive, default=None, help="s of the vehicle's time")
    p.add_argument("--wall-timeout", type=_positive, default=None, help="s of wall time")
    p = sub.add_parser("plot", help="plot a .tlog: altitude, pitch, tensions, winches")
    p.add_argument("file", metavar="FILE.tlog")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--sysid", type=int, default=1)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_plot)
    p = leaf("run", _run, "a scripted operator session (TOML; times in the vehicle's time)")
    p.set_defaults(func=_run_script_handler)
    p.add_argument("script")
    p.add_argument("--tlog", default=None, help="record the session to this .tlog")
    p.add_argument("--plot", default=None, help="plot the tlog into this directory")
    p.add_argument("--relative", action="store_true", help="times from the script's start")
    p.add_argument("--keep-going", action="store_true", help="do not stop at a surprise")
    p.add_argument(
        "--stall-timeout", type=_positive, default=30.0, help="wall s the vehicle's time may stop"
    )


def add_parser(subparsers) -> None:
    """Register ``gs`` on the ``lta`` command's subparsers."""
    p = subparsers.add_parser(
        "gs", help="the ground station (MAVLink): commands, set-points, params, telemetry"
    )
    add_subcommands(p)


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(prog="lta gs", description=__doc__.splitlines()[0])
    add_subcommands(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    """``lta gs ...`` without the ``lta`` front (``python -m groundstation``)."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
