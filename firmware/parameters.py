"""Firmware parameters: declared once (name, unit, range, default, description), stored,
range-checked, and read from / written to ``.parm`` files (``NAME VALUE`` a line, the
format MAVProxy and ArduPilot use).

Names follow MAVLink's rules: at most 16 characters, upper case, a prefix per module
(``SCHED_`` scheduler, ``CTL_`` controller, ``ENV_`` flight envelope, ``WNCH_`` winches,
``EST_`` estimator, ``TT_`` turntable, ``FS_`` failsafes, ``GCS_`` ground link, ``TG_``
minimum-tension governor (declared in ``firmware/tension_governor.py``), ``PG_`` and
``PGM<k>_`` predictive command governor and its model points (``firmware/predictive_governor.py``),
``SCH<p>_`` gain-schedule point p).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

from .controller import FEEDFORWARD_PARAMS
from .predictive_governor import PARAMETERS as _PREDICTIVE_PARAMETERS
from .predictive_governor import model_definitions as _predictive_model_definitions
from .realtime_priority import ARDUPILOT_MAIN_PRIORITY
from .setpoint_shaping import PARAMETERS as _SHAPING_PARAMETERS
from .stall_guard import PARAMETERS as _STALL_GUARD_PARAMETERS
from .state_layout import N_OUT, N_STATE  # noqa: F401 (the schedule's shapes)
from .tension_governor import PARAMETERS as _GOVERNOR_PARAMETERS

N_WINCH = 3
MAX_SCHEDULE_POINTS = 36  # 12 winds x 3 pitch set-points (a two-dimensional schedule)
_NAME_RE = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")


class ParameterError(Exception):
    """A parameter name, value or file that is not acceptable (the message says why)."""


@dataclass(frozen=True)
class ParamDef:
    name: str
    default: float
    minimum: float
    maximum: float
    unit: str
    description: str
    integer: bool = False

    def __post_init__(self):
        if not _NAME_RE.match(self.name):
            raise ValueError(f"parameter name {self.name!r}: expected <= 16 upper-case chars")
        if not self.minimum <= self.default <= self.maximum:
            raise ValueError(f"parameter {self.name}: default outside its range")


def _geometry_definitions() -> list[ParamDef]:
    """Where each tether starts and ends: its attachment on the shroud (body axes, from the
    CG) and its winch (NED, from the origin of the GNSS position), from the vehicle file."""
    out = []
    lines = ("fore", "aft-starboard", "aft-port")
    for i, line in enumerate(lines, start=1):
        for axis, what in zip("XYZ", ("forward", "right", "down"), strict=True):
            out.append(
                ParamDef(f"TETH_ATT{i}_{axis}", 0.0, -100.0, 100.0, "m",
                         f"{line} attachment, {what} of the CG")
            )  # fmt: skip
        for axis, what in zip("NED", ("north", "east", "down"), strict=True):
            out.append(
                ParamDef(f"WNCH_POS{i}_{axis}", 0.0, -1000.0, 1000.0, "m",
                         f"{line} winch position, {what}")
            )  # fmt: skip
    return out


def _base_definitions() -> list[ParamDef]:
    d = ParamDef
    return [
        d("SCHED_LOOP_RATE", 100, 10, 400, "Hz", "control loop rate", integer=True),
        d("SCHED_DEBUG", 0, 0, 1, "", "log scheduler overruns as they happen", integer=True),
        # Real time: the loop's clock starts at the first frame heard (the sensors up, as
        # ArduPilot's setup waits for its IMU), so a plant still starting on the same
        # machine does not take the core from the first ticks; 0 starts at once.
        d("SCHED_BOOT_WAIT", 10.0, 0.0, 60.0, "s", "real time: longest wait for a first frame"),
        # ArduPilot's Linux main loop runs SCHED_FIFO 12: above the time-shared processes
        # (the plant's, other jobs') that, under load, preempted tasks past their budgets
        d(
            "SCHED_RT_PRIO",
            ARDUPILOT_MAIN_PRIORITY,
            0,
            99,
            "",
            "real time: SCHED_FIFO priority (0: time-shared)",
            integer=True,
        ),  # fmt: skip
        # A halted idle CPU (a virtual machine's host) woke the loop's periods ms late on a
        # quiet machine; 0 keeps the idle loop polling, as cyclictest asks by default
        d(
            "SCHED_CPU_LAT",
            0,
            -1,
            1000,
            "us",
            "real time: CPU wake latency asked (-1: none)",
            integer=True,
        ),  # fmt: skip
        # 0 refuses any roll set-point but level; the gains stay as designed (zeroing their roll
        # columns would take part of the roll state feedback out of an LQ servo's split Kd).
        d("CTL_ENABLE_ROLL", 1, 0, 1, "", "accept roll set-points other than level", integer=True),
        d("CTL_ALT_RAMP", 0.5, 0.01, 5.0, "m/s", "altitude set-point ramp rate"),
        # 0: the ramp starts and stops at full rate (firmware/setpoint_shaping.py says why
        # a limit helps under the reference feed-forward)
        d("CTL_ALT_ACC", 0.0, 0.0, 5.0, "m/s/s", "altitude set-point acceleration limit (0 off)"),
        d("CTL_ALT_LEASH", 5.0, 0.0, 100.0, "m", "altitude ramp waits beyond this lag (0 off)"),
        d("CTL_ATT_RAMP", 0.5, 0.01, 10.0, "deg/s", "pitch and roll set-point ramp rate"),
        *(d(*row) for row in _SHAPING_PARAMETERS),  # declared beside the shaping
        d("CTL_AW_GAIN", 2.0, 0.0, 100.0, "1/s", "anti-windup back-calculation gain"),
        *(d(*row) for row in FEEDFORWARD_PARAMS),  # declared beside the law
        d("ENV_ALT_MIN", 20.0, 1.0, 2000.0, "m", "lowest altitude set-point accepted"),
        d("ENV_ALT_MAX", 300.0, 1.0, 2000.0, "m", "highest altitude set-point accepted"),
        d("ENV_PITCH_MIN", 0.0, -30.0, 30.0, "deg", "lowest pitch set-point accepted"),
        d("ENV_PITCH_MAX", 15.0, -30.0, 30.0, "deg", "highest pitch set-point accepted"),
        d("ENV_PITCH_HW", 5.0, -30.0, 30.0, "deg", "pitch ceiling at high wind (ENV_HW_FULL on)"),
        d("ENV_HW_FROM", 6.0, 0.0, 40.0, "m/s", "wind above which the pitch ceiling falls"),
        d("ENV_HW_FULL", 18.0, 0.1, 40.0, "m/s", "wind from which the ceiling is ENV_PITCH_HW"),
        d("ENV_ROLL_MAX", 10.0, 0.0, 30.0, "deg", "largest roll set-point magnitude accepted"),
        d("ENV_TETHER_MAX", 400.0, 10.0, 3000.0, "m", "tether length on each drum"),
        d("WNCH_SPD_MAX", 1.0, 0.05, 5.0, "m/s", "winch line speed limit"),
        d("WNCH_SPD_LW", -1.0, -1.0, 5.0, "m/s", "law's line speed limit at low wind (< 0: off)"),
        d("WNCH_LW_FROM", 5.0, 0.0, 40.0, "m/s", "wind up to which the limit is WNCH_SPD_LW"),
        d("WNCH_LW_FULL", 7.0, 0.1, 40.0, "m/s", "wind from which the limit is WNCH_SPD_MAX"),
        d("WNCH_ACC_MAX", 2.0, 0.05, 20.0, "m/s/s", "winch line acceleration limit"),
        d("WNCH_TAU", 0.8, 0.01, 10.0, "s", "drive time constant (line speed behind command)"),
        d("WNCH_DRUM_R", 0.15, 0.01, 2.0, "m", "drum radius (line speed to drum rev/s)"),
        d("WNCH_GEAR", 10.0, 0.1, 200.0, "", "motor rev per drum rev"),
        d("WNCH_LEN0_1", 150.0, 0.0, 3000.0, "m", "fore line length at encoder zero"),
        d("WNCH_LEN0_2", 150.0, 0.0, 3000.0, "m", "aft-starboard line length at encoder zero"),
        d("WNCH_LEN0_3", 150.0, 0.0, 3000.0, "m", "aft-port line length at encoder zero"),
        d("EST_ALT_TC", 1.0, 0.01, 100.0, "s", "altitude complementary-filter time constant"),
        d("EST_RATE_TC", 0.05, 0.0, 2.0, "s", "low-pass of rates and velocities (0: off)"),
        d("EST_STALE_MS", 50, 10, 5000, "ms", "sensor frame age counted as missing", integer=True),
        d("EST_LEN_TC", 0.3, 0.0, 100.0, "s", "line length from geometry: time constant (0 off)"),
        d("EST_LEN_DB", 0.1, 0.0, 10.0, "m", "line length from geometry: deadband"),
        d("TETH_EA", 0.0, 0.0, 1e9, "N", "tether axial stiffness E A (0: geometry unknown)"),
        d(
            "TT_ENABLE",
            1,
            0,
            1,
            "",
            "turntable points the base into the wind (0: held)",
            integer=True,
        ),
        d("TT_GEAR", 1200.0, 1.0, 100000.0, "", "turntable motor rev per turn of the base"),
        d("TT_HEAD0", 0.0, -360.0, 360.0, "deg", "base heading at turntable encoder zero"),
        d("TT_RATE_MAX", 3.0, 0.05, 20.0, "deg/s", "turntable rate limit"),
        d("TT_ACC_MAX", 1.0, 0.01, 20.0, "deg/s/s", "turntable acceleration limit"),
        d("TT_WIND_TC", 10.0, 0.5, 600.0, "s", "wind direction low-pass for the turntable"),
        d("TT_DEADBAND", 5.0, 0.5, 45.0, "deg", "wind off the base heading before it turns"),
        *_geometry_definitions(),
        d("FS_SENS_TMO", 0.5, 0.05, 10.0, "s", "sensor silence before the sensor failsafe"),
        d("FS_DRV_TMO", 0.5, 0.05, 10.0, "s", "drive heartbeat silence before failsafe"),
        d("FS_GCS_TMO", 5.0, 0.5, 120.0, "s", "ground link silence before the GCS failsafe"),
        d("FS_TENS_MIN", 50.0, 0.0, 10000.0, "N", "tension below which a tether is slack"),
        d("FS_TENS_MAX", 12000.0, 100.0, 100000.0, "N", "tension working limit"),
        d("FS_ALT_SAFE", 50.0, 5.0, 2000.0, "m", "safe altitude of the descend action"),
        d("FS_WIND_MAX", 27.0, 1.0, 60.0, "m/s", "wind above which the vehicle descends"),
        d(
            "FS_ENABLE",
            1,
            0,
            1,
            "",
            "failsafe checks on (0: detection only, no action)",
            integer=True,
        ),
        d("FS_RECOV_S", 3.0, 0.1, 60.0, "s", "fault clear this long before recovery"),
        d("FS_BUS_TMO", 0.3, 0.05, 10.0, "s", "no vehicle CAN frame: bus silent"),
        d("FS_BUS_MIN", 0.8, 0.0, 1.0, "", "fraction of expected frames below: bus degraded"),
        d("FS_BUS_JUNK", 50.0, 1.0, 10000.0, "1/s", "unknown or bad frames a second: junk"),
        d("FS_DRV_TRK", 0.3, 0.01, 10.0, "m", "winch tracking error (commanded - measured)"),
        d("FS_TENS_S", 0.3, 0.0, 10.0, "s", "tension out of band this long: failsafe"),
        d("FS_TENS_SPD", 0.2, 0.01, 2.0, "m/s", "line speed of the tension relief action"),
        d("FS_SLIP_M", 0.5, 0.05, 100.0, "m", "line length off its encoder: tether slip"),
        d("FS_SLIP_TC", 3.0, 0.1, 600.0, "s", "time constant of the slip monitor's reference"),
        d("FS_FRZ_TMO", 1.0, 0.0, 60.0, "s", "sensor frame unchanged this long: frozen (0 off)"),
        d("FS_ALT_INNOV", 1.0, 0.05, 100.0, "m", "altimeter innovation limit"),
        d("FS_ATT_INNOV", 2.0, 0.1, 45.0, "deg", "attitude innovation limit"),
        d("FS_INNOV_S", 0.3, 0.01, 10.0, "s", "time constant of the innovation monitor"),
        d("FS_REF_TC", 20.0, 1.0, 600.0, "s", "kinematic references' correction time constant"),
        d("FS_WIND_HYS", 2.0, 0.0, 20.0, "m/s", "wind below FS_WIND_MAX by this: recovered"),
        d("FS_WIND_TC", 5.0, 0.1, 60.0, "s", "wind failsafe's low-pass time constant"),
        d("FS_WIND_S", 0.0, 0.0, 60.0, "s", "mean wind over FS_WIND_MAX this long: descend"),
        d(
            "FS_RESTART_ARM",
            0,
            0,
            1,
            "",
            "after a restart in flight: 0 disarmed until armed, 1 arm and HOLD",
            integer=True,
        ),
        d(
            "GCS_SYSID",
            255,
            1,
            255,
            "",
            "primary ground station: the link-loss watchdog follows it while GCS_ALLOW is set",
            integer=True,
        ),
        d(
            "GCS_ALLOW",
            0,
            0,
            255,
            "",
            "0: commands and parameter sets from any ground station (MAV_TYPE_GCS); N: from "
            "system N only. A system id is no credential: signing is the access control",
            integer=True,
        ),
        # the minimum-tension governor's, declared beside it (firmware/tension_governor.py)
        *(d(n, v, lo, hi, u, txt, integer=i) for n, v, lo, hi, u, txt, i in _GOVERNOR_PARAMETERS),
        # the stall guard's, declared beside it (firmware/stall_guard.py)
        *(
            d(n, v, lo, hi, u, txt, integer=i)
            for n, v, lo, hi, u, txt, i in _STALL_GUARD_PARAMETERS
        ),
        # the predictive governor's and its model points', declared beside it
        *(
            d(n, v, lo, hi, u, txt, integer=i)
            for n, v, lo, hi, u, txt, i in (
                *_PREDICTIVE_PARAMETERS,
                *_predictive_model_definitions(),
            )
        ),
    ]


def schedule_names(point: int) -> dict[str, list[str]]:
    """Parameter names of gain-schedule point ``point``, grouped by what they hold."""
    p = f"SCH{point}_"
    return {
        "wind": [p + "WIND"],
        "pitch": [p + "PITCH"],
        "K": [f"{p}K{i}_{j:02d}" for i in range(N_WINCH) for j in range(N_STATE)],
        "KP": [f"{p}KP{i}_{j}" for i in range(N_WINCH) for j in range(N_OUT)],
        "KI": [f"{p}KI{i}_{j}" for i in range(N_WINCH) for j in range(N_OUT)],
        "X0": [f"{p}X0_{j:02d}" for j in range(N_STATE)],
    }


def reference_names(point: int) -> dict[str, list[str]]:
    """Parameter names of point ``point``'s reference feed-forward gains, (3 x 3) each:
    ``KA`` per unit of set-point away from the trim's outputs and ``KV`` per unit rate of
    its ramp (``tools/design/reference_feedforward.py``; :mod:`firmware.controller`).
    Optional: a schedule without them has no reference feed-forward."""
    p = f"SCH{point}_"
    return {
        g: [f"{p}{g}{i}_{j}" for i in range(N_WINCH) for j in range(N_OUT)] for g in ("KA", "KV")
    }


def _schedule_definitions() -> list[ParamDef]:
    d = ParamDef
    defs = [d("SCH_COUNT", 0, 0, MAX_SCHEDULE_POINTS, "", "gain-schedule points", integer=True)]
    big = 1e6
    for point in range(MAX_SCHEDULE_POINTS):
        names = schedule_names(point)
        defs.append(d(names["wind"][0], 0.0, 0.0, 60.0, "m/s", f"point {point}: wind speed"))
        defs.append(
            d(
                names["pitch"][0],
                0.0,
                -30.0,
                30.0,
                "deg",
                f"point {point}: pitch set-point (one value: over wind alone)",
            )
        )
        defs += [d(n, 0.0, -big, big, "m/s per state unit", f"point {point}: LQR gain")
                 for n in names["K"]]  # fmt: skip
        defs += [d(n, 0.0, -big, big, "m/s per output unit", f"point {point}: PI proportional")
                 for n in names["KP"]]  # fmt: skip
        defs += [d(n, 0.0, -big, big, "m/s per output unit s", f"point {point}: PI integral")
                 for n in names["KI"]]  # fmt: skip
        defs += [d(n, 0.0, -1e5, 1e5, "state unit", f"point {point}: trim state")
                 for n in names["X0"]]  # fmt: skip
        ref = reference_names(point)
        defs += [d(n, 0.0, -big, big, "m/s per output unit", f"point {point}: reference "
                   "feed-forward") for n in ref["KA"]]  # fmt: skip
        defs += [d(n, 0.0, -big, big, "m/s per output unit/s", f"point {point}: ramp "
                   "feed-forward") for n in ref["KV"]]  # fmt: skip
    return defs


DEFINITIONS: tuple[ParamDef, ...] = tuple(_base_definitions() + _schedule_definitions())
BY_NAME: dict[str, ParamDef] = {p.name: p for p in DEFINITIONS}


class ParamStore:
    """The live parameter values, in declaration order (the MAVLink index)."""

    def __init__(self, defs: tuple[ParamDef, ...] = DEFINITIONS):
        self.defs = defs
        self.by_name = {p.name: p for p in defs}
        self.index = {p.name: i for i, p in enumerate(defs)}
        self.values = {p.name: float(p.default) for p in defs}
        self.rejected = 0
        # +1 at every change of a value: what is derived from the values can be cached
        # against it (the estimator's per-tick constants)
        self.version = 0

    def __len__(self) -> int:
        return len(self.defs)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def check(self, name: str, value: float) -> str | None:
        """Why ``value`` cannot be set for ``name``, or None when it can."""
        p = self.by_name.get(name)
        if p is None:
            return f"unknown parameter {name!r}"
        if not isinstance(value, int | float) or not math.isfinite(value):
            return f"{name}: expected a finite number, got {value!r}"
        if not p.minimum <= value <= p.maximum:
            return f"{name}: {value:g} outside [{p.minimum:g}, {p.maximum:g}] {p.unit}".rstrip()
        if p.integer and value != int(value):
            return f"{name}: expected an integer, got {value:g}"
        return None

    def set(self, name: str, value: float) -> str | None:
        """Set a value if it is acceptable; returns None, or the reason it was refused."""
        why = self.check(name, value)
        if why is None:
            self.values[name] = float(value)
            self.version += 1
        else:
            self.rejected += 1
        return why

    def update(self, values: dict[str, float]) -> None:
        """Set many values; all or nothing (ParameterError names the first bad one)."""
        for name, value in values.items():
            why = self.check(name, value)
            if why:
                raise ParameterError(why)
        for name, value in values.items():
            self.values[name] = float(value)
        self.version += 1

    def load_parm(self, path: str | Path) -> int:
        """Load a ``.parm`` file (all or nothing); returns the number of values set."""
        values = read_parm(path)
        self.update(values)
        return len(values)

    def save_parm(self, path: str | Path) -> None:
        """Write every value as ``NAME VALUE`` lines (atomically, :func:`write_parm`)."""
        write_parm(path, {p.name: self.values[p.name] for p in self.defs})


#: the rig's calibration (``rig.parm``, made from the vehicle file and the trim): without
#: it the firmware cannot turn encoder counts into line lengths and line speeds. Their
#: defaults are placeholders, so they must come from a file.
RIG_CALIBRATION = ("WNCH_DRUM_R", "WNCH_GEAR", "WNCH_LEN0_1", "WNCH_LEN0_2", "WNCH_LEN0_3")


def missing_required(values: dict[str, float], need_rig: bool = True) -> str | None:
    """What a set of loaded parameter values lacks to fly, or None when it lacks nothing.

    Parameters
    ----------
    values : dict
        The values read from the ``--params`` files, layered (name -> value).
    need_rig : bool
        Whether the rig calibration must be there (a campaign makes it for each run).

    Returns
    -------
    str or None
        e.g. ``"no gain schedule (SCH_COUNT missing or 0): add a gains.parm made by lta
        design"``; several lacks are joined with ``"; "``.
    """
    lacks = []
    count = int(values.get("SCH_COUNT", 0))
    if count <= 0:
        lacks.append("no gain schedule (SCH_COUNT missing or 0): add a gains.parm made by "
                     "lta design")  # fmt: skip
    else:
        for point in range(count):
            gone = [n for ns in schedule_names(point).values() for n in ns if n not in values]
            if gone:
                lacks.append(f"gain schedule point {point} of SCH_COUNT {count} incomplete "
                             f"({len(gone)} values missing, e.g. {gone[0]})")  # fmt: skip
                break
    rig = [n for n in RIG_CALIBRATION if need_rig and n not in values]
    if rig:
        lacks.append(f"no rig calibration ({', '.join(rig)} missing): add the rig.parm of "
                     "lta hil / lta sim")  # fmt: skip
    return "; ".join(lacks) or None


def read_layers(paths, *, require: bool = True, need_rig: bool = True) -> dict[str, float]:
    """Read ``.parm`` files and layer them in order (a later file's value wins, as
    MAVProxy's ``param load`` does one after another).

    Parameters
    ----------
    paths : sequence of str or Path
        The files, in the order given on the command line (``--params`` repeated).
    require : bool
        Refuse a set that lacks a gain schedule or the rig calibration
        (:func:`missing_required`; ``need_rig`` False: the schedule only).

    Raises
    ------
    ParameterError
        A bad file (named, with its line), or what the set lacks, naming the files.
    """
    out: dict[str, float] = {}
    for p in paths:
        out.update(read_parm(p))
    why = missing_required(out, need_rig) if require else None
    if why:
        raise ParameterError(f"--params {' '.join(str(p) for p in paths)}: {why}")
    return out


def format_value(v: float) -> str:
    return repr(int(v)) if v == int(v) and abs(v) < 1e15 else repr(float(v))


def write_parm(path: str | Path, values: dict[str, float], header: str = "") -> None:
    """Write a ``.parm`` file atomically: the one writer of the project's ``.parm`` files.

    Parameters
    ----------
    path : str or Path
        The file; it is replaced whole (a temporary file beside it, fsync, rename), so a
        reader or a crash never sees half a file.
    values : dict
        Name -> value, written ``NAME VALUE`` a line in the dict's order.
    header : str
        Comment lines written first (each prefixed ``# ``).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with tmp.open("w") as f:
            for line in header.splitlines():
                f.write(f"# {line}\n")
            for name, value in values.items():
                f.write(f"{name} {format_value(value)}\n")
            f.flush()
            os.fsync(f.fileno())
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)  # a write that failed leaves the old file, no debris


def read_parm(path: str | Path) -> dict[str, float]:
    """Parse a ``.parm`` file: ``NAME VALUE`` (comma or blanks), ``#`` comments.

    Raises
    ------
    ParameterError
        Naming the file and line of the first bad entry.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path}: cannot read parameter file ({exc})") from None
    out: dict[str, float] = {}
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = re.split(r"[,\s]+", line)
        if len(parts) != 2:
            raise ParameterError(f"{path}:{lineno}: expected 'NAME VALUE', got {raw.strip()!r}")
        name, text_value = parts
        try:
            value = float(text_value)
        except ValueError:
            raise ParameterError(
                f"{path}:{lineno}: {name}: expected a number, got {text_value!r}"
            ) from None
        if name not in BY_NAME:
            raise ParameterError(f"{path}:{lineno}: unknown parameter {name!r}")
        out[name] = value
    return out
