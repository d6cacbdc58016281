"""The flight-controller application: CAN in, estimator, LQR + multivariable PI, winch
commands out, on a fixed-rate task table.

Time: in lockstep every tick is one sync frame and all time (scheduling, timeouts, the
estimator's ages) is the sync frame's simulated time; a repeated sync counter (the plant
re-sending after a lost frame) is answered with the commands already computed. In real time
the loop is paced by a monotonic clock and missed deadlines are counted.

Modes (MAVLink custom_mode, numbered in ``firmware/mavlink/lta_hil_mavlink.toml``):
STANDBY (winches idle), HOLD (hold the set-points in force), TRACK (follow the operator's
set-points, ramped), MANUAL (operator winch rates), RECOVER (controlled reel-in toward the
dock altitude).
"""

from __future__ import annotations

import collections
import contextlib
import csv
import gc
import logging
import math
import operator
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .can.codegen import FIELD_INT, compile_frames_payloads, compile_frames_unpack, range_test
from .can.database import (
    AXIS_STATE_CLOSED_LOOP_CONTROL,
    AXIS_STATE_IDLE,
    BadFrame,
    CanCodec,
    CanDatabaseError,
    UnknownFrame,
    turn_rate_to_motor_rps,
    turntable_message,
)
from .control_period import control_period
from .controller import MultivariablePI, lowpass_coefficient, wind_feedforward_gain
from .estimator import CONSTS_SIZE, Estimator
from .failsafe import (
    FREEZE_CHECKED,
    FailsafeActions,
    FailsafeInputs,
    FailsafeManager,
)
from .frame_kernel import SteadyRunLayout, steady_run
from .gain_schedule import GainSchedule
from .log_text import decimals_of, format_rows
from .mavlink.contract import HOLD, MANUAL, MODE_NAMES, RECOVER, STANDBY, TRACK
from .parameters import ParameterError, ParamStore
from .predictive_governor import PredictiveGovernor
from .realtime_priority import cpu_latency_request, realtime_policy
from .schedule_follower import SCHEDULE_PERIOD, ScheduleFollower
from .scheduler import Scheduler, Task
from .setpoint_shaping import shaped_step, shaping_at
from .stall_guard import stall_guard
from .state_layout import LINE_LENGTHS, LU0, OUTPUT_C, PHI, THETA, ZD
from .tension_governor import TensionGovernor, governor_step_into, hand_back, hand_back_into
from .turntable import TurntablePointer
from .wind_schedule import high_wind_blend

log = logging.getLogger("firmware")

# A roll set-point within this of level is accepted where roll is not controlled (level is
# what the symmetric trim flies; the ground stations send roll 0 with every pitch command).
ROLL_LEVEL_TOL = math.radians(0.5)
PITCH_LIMIT_HYST = math.radians(0.5)  # the "limit lifted" notice waits for this much room


def line_speed_limit(p, wind: float | None) -> float:
    """The control law's winch line speed limit (m/s) at a mean wind (m/s).

    WNCH_SPD_MAX, or with WNCH_SPD_LW >= 0: WNCH_SPD_LW up to WNCH_LW_FROM (and before the
    first anemometer frame), rising linearly to WNCH_SPD_MAX at WNCH_LW_FULL, never above
    it, nor below 0.05 m/s (WNCH_SPD_MAX's own floor). Why: a lift-dominated shroud at the
    envelope's bottom (bat_paper at 4 m/s, its lift transition) loses its lines' tension
    in the lulls to the law's own full-speed line motion; with the lines moved at 0.2 m/s
    it keeps them taut (``tools/experiments/results/turbulence/envelope/README.md``).
    Failsafe actions and manual speeds are not this limit's.
    """
    top = p["WNCH_SPD_MAX"]
    low = p["WNCH_SPD_LW"]
    if low < 0.0:
        return top
    low = max(low, 0.05)
    return min(top, high_wind_blend(low, top, wind, p["WNCH_LW_FROM"], p["WNCH_LW_FULL"]))


def pitch_ceiling(p, wind: float | None) -> float:
    """Highest pitch (rad) the set-point ramp may follow at a mean wind (m/s).

    ENV_PITCH_MAX up to ENV_HW_FROM, falling linearly to ENV_PITCH_HW at ENV_HW_FULL and
    held there; never below ENV_PITCH_MIN. At high wind a high pitch is a high lift: the
    shroud flown at 9 deg in the fault table's turbulence departs in roll and yaw at 16-23
    m/s (and at 7 deg at 20-23 m/s), at 5-6.5 deg it does not. Without a wind reading
    (before the first anemometer frame) the ceiling is ENV_PITCH_MAX.
    """
    top = p["ENV_PITCH_MAX"]
    top = min(top, high_wind_blend(top, p["ENV_PITCH_HW"], wind, p["ENV_HW_FROM"],
                                   p["ENV_HW_FULL"]))  # fmt: skip
    return math.radians(max(top, p["ENV_PITCH_MIN"]))


#: estimator input fed by each sensor frame (the failsafes name the input that failed)
FRAME_SOURCE = {
    "IMU_Attitude": "imu_att", "IMU_Rates": "imu_rate", "GNSS_Altitude": "alt",
    "GNSS_Position": "gnss_pos", "GNSS_Velocity": "gnss_vel",
}  # fmt: skip
CLEAR_RETRY_US = 500_000  # a drive's error is cleared at most every 0.5 s
TURNTABLE_RATE_HZ = 10.0  # the base turns at a few deg/s: 10 Hz is plenty
GC_RATE_HZ = 1.0  # the loop's garbage collection: a slow slot, as a firmware's idle task
#: Kinds of run of frames (ids in order) whose decoders ``on_frames`` keeps: a clean
#: bus has two (a period's frames, with and without the 10 Hz ones)
RUN_DECODERS_MAX = 64
_arbitration_id = operator.attrgetter("arbitration_id")
#: One row of ``firmware_log.csv`` in one formatting operation: exactly the bytes
#: ``csv.writer`` wrote for the row of ``f"{v:.4f}"``-style strings and the mode and armed
#: integers (no field needs quoting; the writer's line end is "\r\n").
LOG_ROW = "%.3f,%d,%d,%.4f,%.6f,%.6f,%.4f,%.6f,%.6f,%.5f,%.5f,%.5f,%.3f,%.4f,%.4f,%.4f\r\n"
LOG_DECIMALS = decimals_of(LOG_ROW)  # the row's fields for the compiled formatter
LOG_ROWS_COMPILED = 8  # from this many rows a flush formats them by one compiled call


@dataclass
class DriveStatus:
    state: int = 0
    error: int = 0
    last_heartbeat_us: int | None = None
    error_seen: int = 0  # the last non-zero error word reported
    last_clear_us: int | None = None


@dataclass
class Counters:
    frames: int = 0
    unknown_frames: int = 0
    bad_frames: int = 0
    sync_repeats: int = 0
    sync_gaps: int = 0
    commands_sent: int = 0
    out_of_range: int = 0  # sensor frames with a value outside the DBC range: dropped
    frozen_frames: int = 0  # sensor frames unchanged for FS_FRZ_TMO: dropped
    events: list = field(default_factory=list)


class FlightController:
    """The firmware. ``bus`` is any python-can bus; ``params`` a loaded ParamStore."""

    def __init__(
        self,
        params: ParamStore,
        bus,
        *,
        codec: CanCodec | None = None,
        realtime: bool = False,
        log_dir: Path | None = None,
        mission: list | None = None,
        autostart: bool = False,
        loop_delay_s: float = 0.0,
        exec_clock=time.perf_counter_ns,
        log_rate: float | None = None,
    ):
        self.p = params
        self.bus = bus
        self.codec = codec or CanCodec()
        self.realtime = realtime
        self.rate = float(params["SCHED_LOOP_RATE"])
        self.dt = 1.0 / self.rate
        self.est = Estimator(params)
        self.follower = ScheduleFollower(GainSchedule(params))  # wind_f and schedule
        k, kp, ki, x0 = self.schedule.at(self.schedule.wind[0])
        self.ctl = MultivariablePI(
            k,
            kp,
            ki,
            OUTPUT_C,
            x0,
            np.zeros(3),
            self.dt,
            speed_limit=params["WNCH_SPD_MAX"],
            accel_limit=params["WNCH_ACC_MAX"],
            aw_gain=params["CTL_AW_GAIN"],
        )
        self.governor = TensionGovernor.from_params(params, self.dt)
        try:
            self.predictive = PredictiveGovernor.from_params(params, self.dt)
        except ValueError as exc:  # PG_ENABLE 1 in a file with no model: not a flight
            raise ParameterError(str(exc)) from None
        self._wind_dev_used = 0.0  # the wind feed-forward's input this period (the law's)
        self.mode = STANDBY
        self.armed = False
        self.autostart = autostart
        self.mission = sorted(mission or [], key=lambda s: s[0])
        self.target = None  # (altitude m, pitch rad, roll rad)
        self.setpoint = None  # ramped set-point in force
        self.pitch_limited = False  # the wind's pitch ceiling is holding the target down
        self.manual_rate = np.zeros(3)
        self.commands = np.zeros(3)  # line speed, m/s
        self.line_speed_sent = np.zeros(3)  # what the last Set_Input_Vel frames said, m/s
        self._sent = (0.0, 0.0, 0.0)  # the same as a tuple of floats
        self.setpoint_rate = [0.0, 0.0, 0.0]  # the set-point ramp's rates this tick
        self._alt_speed = 0.0  # the altitude set-point's speed (CTL_ALT_ACC > 0), m/s
        self._alt_accel = 0.0  # CTL_ALT_ACC, cached with the ramp rates
        self.alt_leash_held = False  # the altitude ramp waits for the vehicle
        self.drives = [DriveStatus() for _ in range(3)]
        self.turntable = DriveStatus()  # node 4, the base's turntable
        self.pointer = TurntablePointer(params)
        self.wind_dir_raw = None  # deg, the anemometer's last direction (from)
        self.now_us = 0
        self.scheduler_policy = "lockstep"  # the real-time loop's OS policy, once it runs
        self.cpu_latency = "lockstep"  # and its CPU wake-up latency request
        self.last_counter = None
        self.counters = Counters()
        self.loop_delay_s = loop_delay_s
        self._gc_in_table = False  # the collector runs in the "gc" task, not on its own
        # A restart in flight (``resume_in_flight``): disarmed until the operator arms, or
        # FS_RESTART_ARM 1 arms and holds once the estimator is ready.
        self.resumed = False
        self.resume_reported = False
        self._log_flushed_us = 0
        self.x_est = np.zeros(18)
        self.metres_per_rev = 2.0 * math.pi * params["WNCH_DRUM_R"] / params["WNCH_GEAR"]
        tasks = [
            Task("control", self._control_task, self.rate, budget_us=3000, priority=0),
            Task("failsafe", self._failsafe_task, 20.0, budget_us=1000, priority=1),
            Task("drives", self._drive_task, 10.0, budget_us=1000, priority=1),
            Task("mission", self._mission_task, 10.0, budget_us=500, priority=2),
            Task("turntable", self._turntable_task, TURNTABLE_RATE_HZ, budget_us=500, priority=2),
            Task("schedule", self._schedule_task, 1 / SCHEDULE_PERIOD, budget_us=2000, priority=3),
            # Last in its tick: the garbage collector's slot (``collector_in_task_table``).
            Task("gc", self._gc_task, GC_RATE_HZ, budget_us=2000, priority=10),
        ]
        self.log_file = None
        self._log_rows: list[tuple] = []  # firmware_log.csv rows not yet written (_log_task)
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
            self.log_file = (log_dir / "firmware_log.csv").open("w", newline="")
            format_rows([(0.0,) * len(LOG_DECIMALS)], LOG_DECIMALS, LOG_ROW)  # compiled now
            self.log_writer = csv.writer(self.log_file)
            self.log_writer.writerow(
                [
                    "t_s",
                    "mode",
                    "armed",
                    "sp_alt",
                    "sp_pitch",
                    "sp_roll",
                    "est_alt",
                    "est_pitch",
                    "est_roll",
                    "cmd1",
                    "cmd2",
                    "cmd3",
                    "wind_f",
                    "est_lu1",
                    "est_lu2",
                    "est_lu3",
                ]
            )
            rate = self.rate if log_rate is None else min(self.rate, log_rate)
            tasks.append(Task("log", self._log_task, rate, budget_us=1000, priority=9))
        self.tensions = np.full(3, np.nan)  # load cells, N
        self.mavlink = None  # the MAVLink link sets itself here when attached
        self.failsafe = None  # the active failsafe's name (HEARTBEAT says CRITICAL), or None
        self.fs = FailsafeManager(params, self.rate)
        self.sensor_why: dict[str, str] = {}  # why a sensor input is failing, for the events
        self._last_bytes: dict[str, tuple[bytes, int]] = {}  # freeze check
        self._dispatch = self._dispatch_table()
        # frame id -> compiled message where the id is one message's alone, for the paths
        # of a run of frames (on_frames)
        ids = collections.Counter(mc.frame_id for mc in self.codec.compiled.values())
        self._by_arbitration_id = {
            mc.frame_id: mc for mc in self.codec.compiled.values() if ids[mc.frame_id] == 1
        }
        self._run_decoders: dict[tuple, object] = {}  # ids of a run -> on_frames' decoder
        # runs first tried as a compiled steady run (_steady_run_lines; False: each frame's
        # path in Python always, its reference)
        self.steady_runs = True
        # the control task's steady period as one compiled call (_steady_control; False:
        # the task in Python always, its reference)
        self.compiled_control = True
        self._input_vel = [self.codec.compiled[f"Winch{n}_Set_Input_Vel"] for n in (1, 2, 3)]
        self._input_vel_frames = self.codec.group_frames(self._input_vel)
        self._ramp_key = self._ceiling_key = None  # _ramp_rates', _pitch_ceiling's caches
        self._steady_key = None  # _steady_parameters' cache
        self._shaping_scheduled = False  # CTL_*_HW set: _ramp_rates follows the wind
        self._tt_input_vel = self.codec.compiled[turntable_message("Set_Input_Vel")]
        self._load_kernels()
        self.scheduler = Scheduler(
            tasks, self.rate, exec_clock=exec_clock, record_jitter=realtime,
            cpu_clock=time.thread_time_ns if realtime else None,
        )  # fmt: skip

    @property
    def schedule(self) -> GainSchedule:
        return self.follower.schedule

    @property
    def wind_f(self) -> float | None:
        """The filtered wind the gains in force were picked at, m/s (None: no reading)."""
        return self.follower.wind_f

    @wind_f.setter
    def wind_f(self, value: float | None) -> None:
        self.follower.wind_f = value

    def add_task(self, task: Task) -> None:
        """Add a task to the table (the MAVLink link registers its own)."""
        self.scheduler.tasks = sorted([*self.scheduler.tasks, task], key=lambda t: t.priority)

    # ------------------------------------------------------------------ events
    def event(self, text: str, severity: str = "info"):
        """A state change the operator must hear of (STATUSTEXT once MAVLink is attached)."""
        self.counters.events.append((self.now_us, severity, text))
        log.info("%.2f s: %s", self.now_us * 1e-6, text)

    def measured_outputs(self):
        x = self.x_est
        return -x[ZD], x[THETA], x[PHI]

    def arm(self) -> str | None:
        if not self.est.ready():
            return "estimator not ready: sensor frames missing"
        if self.armed:
            return None
        self.armed = True
        self.ctl.reset()
        self._schedule_task(self.now_us)  # the gains of the wind now, before the first step
        self._bumpless()
        self.event("armed")
        return None

    def disarm(self) -> str | None:
        self.armed = False
        self.set_mode(STANDBY)
        self.event("disarmed")
        return None

    def set_mode(self, mode: int) -> str | None:
        if mode not in MODE_NAMES:
            return f"unknown mode {mode}"
        if mode != STANDBY and not self.armed:
            return "disarmed: arm first"
        if mode != self.mode:
            if mode in (HOLD, TRACK, RECOVER):
                if self.setpoint is None:
                    self.setpoint = list(self.measured_outputs())
                if self.target is None or mode == HOLD:
                    self.target = tuple(self.setpoint)
                self._bumpless()
            if mode == MANUAL:
                self.manual_rate[:] = 0.0
            self.mode = mode
            self.event(f"mode {MODE_NAMES[mode]}")
        return None

    def set_target(self, altitude=None, pitch=None, roll=None) -> str | None:
        """New operator set-point (altitude m, pitch rad, roll rad; None keeps the old)."""
        cur = self.target or tuple(self.measured_outputs())
        alt = cur[0] if altitude is None else altitude
        pit = cur[1] if pitch is None else pitch
        rol = cur[2] if roll is None else roll
        p = self.p
        if not p["ENV_ALT_MIN"] <= alt <= p["ENV_ALT_MAX"]:
            return f"altitude {alt:.1f} m outside [{p['ENV_ALT_MIN']:g}, {p['ENV_ALT_MAX']:g}] m"
        if not math.radians(p["ENV_PITCH_MIN"]) <= pit <= math.radians(p["ENV_PITCH_MAX"]):
            return (
                f"pitch {math.degrees(pit):.1f} deg outside [{p['ENV_PITCH_MIN']:g}, "
                f"{p['ENV_PITCH_MAX']:g}] deg"
            )
        if abs(rol) > math.radians(p["ENV_ROLL_MAX"]):
            return f"roll {math.degrees(rol):.1f} deg beyond +-{p['ENV_ROLL_MAX']:g} deg"
        if roll is not None and abs(roll) > ROLL_LEVEL_TOL and not p["CTL_ENABLE_ROLL"]:
            return (f"roll {math.degrees(roll):.1f} deg: roll set-points are off "
                    "(CTL_ENABLE_ROLL 0); only 0 is accepted")  # fmt: skip
        if roll is not None and abs(roll) > ROLL_LEVEL_TOL and not self.roll_controlled():
            # Before the first anemometer frame the gains in force are the lowest point's.
            wind = self.schedule.wind[0] if self.wind_f is None else self.wind_f
            return (
                f"roll {math.degrees(roll):.1f} deg: roll is not a controlled output at "
                f"{wind:.1f} m/s (the gain schedule leaves it out there); only 0 is accepted"
            )
        # Tether needed: at least the altitude plus the trim's downwind drift, on every drum.
        need = alt + max(0.0, float(np.max(self.x_est[LINE_LENGTHS])) + self.x_est[ZD])
        if need > p["ENV_TETHER_MAX"]:
            return (
                f"altitude {alt:.1f} m needs about {need:.0f} m of tether, "
                f"drums hold {p['ENV_TETHER_MAX']:g} m"
            )
        self.target = (alt, pit, rol)
        self.event(
            f"target altitude {alt:.1f} m, pitch {math.degrees(pit):.1f} deg, "
            f"roll {math.degrees(rol):.1f} deg"
        )
        return None

    def roll_controlled(self) -> bool:
        """Whether the gains in force act on the roll error (the schedule leaves roll out
        at the points where its loop would not decay: there the roll column is zero)."""
        return bool(np.any(np.abs(self.ctl.Ki[:, 2]) > 0.0))

    def _bumpless(self):
        """Preload the integral so the first command after a switch is the current one."""
        if self.setpoint is None:
            return
        self._alt_speed = 0.0  # the set-point starts again from rest
        self.ctl.preload_integral(self.est.in_base_frame(self.x_est), self.setpoint,
                                  self.commands)  # fmt: skip

    # ------------------------------------------------------------------ CAN input
    def _frame_handlers(self) -> dict:
        """Message name -> its handler: (the callable, its arguments as source over the
        frame's time ``t`` and values ``{v}``, a tuple in the DBC's signal order): the
        handler's call is written into the frame's generated block (:meth:`_frame_block`;
        the vehicle's frames without one are ignored: IMU_Accel, the firmware's own
        commands)."""
        est = self.est
        deg = "{v}[0] * d2r, {v}[1] * d2r, {v}[2] * d2r"  # the IMU's degrees in radians
        handlers = {
            "IMU_Attitude": (est.on_attitude, f"t, {deg}"),
            "IMU_Rates": (est.on_rates, f"t, {deg}"),
            "GNSS_Altitude": (est.on_altitude, "t, {v}[0], {v}[1]"),
            "GNSS_Position": (est.on_gnss_position, "t, {v}[0], {v}[1]"),
            "GNSS_Velocity": (est.on_gnss_velocity, "t, {v}[0], {v}[1], {v}[2]"),
            "Anemometer": (self._on_anemometer, "t, {v}"),
            turntable_message("Get_Encoder_Estimates"): (est.on_turntable, "t, {v}[0], {v}[1]"),
            turntable_message("Heartbeat"): (self._on_turntable_heartbeat, "t, {v}"),
        }
        for i in range(3):
            n = i + 1
            handlers[f"Winch{n}_Get_Encoder_Estimates"] = (
                est.on_encoder,
                f"t, {i}, {{v}}[0], {{v}}[1]",
            )
            handlers[f"Winch{n}_Heartbeat"] = (self._on_heartbeat, f"t, {i}, {{v}}")
            handlers[f"LoadCell{n}"] = (self._on_tension, f"t, {i}, {{v}}")
        return handlers

    def _frame_stores(self) -> dict:
        """The handlers of :meth:`_frame_handlers` that, for a frame whose values are all
        finite, only store them and note the frame's time, written out as data for the
        compiled steady run (:mod:`firmware.frame_kernel`): message name -> (per signal:
        (index into the estimator's ``_inputs`` or -1, the factor of the handler's
        argument, index into ``tensions`` or -1), the handler's other statements as
        source over ``est``, ``est_last`` (``est.last``), the frame's time ``t`` and its
        values ``{0}``, ``{1}``, ... (``str.format`` fields)). Each is its handler's
        effect, bit for bit
        (``tests/firmware/test_steady_run_matches_the_frame_path.py``)."""
        ix, d2r = Estimator.input_index, math.pi / 180.0
        stores = {
            "IMU_Attitude": ([(ix("att_meas", j), d2r, -1) for j in range(3)],
                             ["est_last['imu_att'] = t"]),
            "IMU_Rates": ([(ix("rate", j), d2r, -1) for j in range(3)],
                          ["est_last['imu_rate'] = t", "est._rate_frames += 1"]),
            "GNSS_Position": ([(ix("pos_ne", j), 1.0, -1) for j in range(2)],
                              ["est_last['gnss_pos'] = t"]),
            "GNSS_Velocity": ([(ix("v_ned", j), 1.0, -1) for j in range(3)],
                              ["est_last['gnss_vel'] = t"]),
            "GNSS_Altitude": ([(-1, 1.0, -1)] * 2,
                              ["est_last['alt'] = t", "est.alt_meas = {0}", "est.alt_vz = {1}"]),
            turntable_message("Get_Encoder_Estimates"): (
                [(-1, 1.0, -1)] * 2,
                ["est.base_turn = est.turn_of({0})", "est.last_turntable_us = t"],
            ),
        }  # fmt: skip
        for i in range(3):
            n = i + 1
            stores[f"Winch{n}_Get_Encoder_Estimates"] = (
                [(ix("enc_pos", i), 1.0, -1), (ix("enc_vel", i), 1.0, -1)],
                [f"est_last['enc{n}'] = t"],
            )
            stores[f"LoadCell{n}"] = (  # its Tension (the Status unused)
                [(ix("tension", i), 1.0, i), (-1, 1.0, -1)],
                [f"est.tension_t_us[{i}] = t"],
            )
        return stores

    def _dispatch_table(self) -> dict:
        """(frame id, extended) -> (the message's path, its length, its ``unpack``): one
        lookup a frame. The path is ``path(msg, values)`` (``values`` the ``unpack`` of
        the frame's data), :meth:`_compile_frame_code` of the one message."""
        self._handlers = self._frame_handlers()
        table = {}
        for mc in self.codec.compiled.values():
            path = self._compile_frame_code([mc], run=False)
            table[(mc.frame_id, mc.is_extended)] = (path, mc.length, mc.unpack)
        return table

    def _compile_frame_code(self, codecs, run: bool):
        """Generate the firmware's path of frames of the messages ``codecs``, in order:
        each message's block (:meth:`_frame_block`) after the other.

        ``run`` False (one message): ``path(msg, values)`` for a frame already checked
        and decoded (:meth:`on_frame`). ``run`` True: ``run(frames) -> bool`` for a run
        of frames of exactly those messages, checked and decoded by one generated codec
        call (:func:`~firmware.can.codegen.compile_frames_unpack`), counted, then each
        frame's block; False, with nothing done, if the run is not exactly such frames.
        Both are made from the same blocks, so a frame does the same whichever way it
        comes (the per-frame path of the hubs and the real-time loop, or a period's
        frames drained at once in process)."""
        scope = {
            "self": self, "_monotonic": time.monotonic, "plausible": self._plausible,
            "last_bytes": self._last_bytes, "why": self.sensor_why,
        }  # fmt: skip
        n = len(codecs)
        if run:
            scope["unpack_frames"] = compile_frames_unpack(codecs)[0]
            lines = ["def run(frames):"]
            if self.steady_runs:
                lines += [f"    {line}" for line in self._steady_run_lines(codecs, scope)]
            lines += ["    decoded = unpack_frames(frames)", "    if decoded is None:",
                      "        return False"]  # fmt: skip
            if n:
                lines += [f"    {', '.join(f'f{i}' for i in range(n))}, = frames",
                          f"    {', '.join(f'v{i}' for i in range(n))}, = decoded"]  # fmt: skip
            # counted at once: nothing reads the count while a run is handled
            lines.append(f"    self.counters.frames += {n}")
        else:
            lines = ["def path(f0, v0):"]
        for i, mc in enumerate(codecs):
            lines.append(f"    # {mc.name}")
            lines += [f"    {line}" for line in self._frame_block(i, mc, scope)]
        lines.append("    return True" if run else "    return None")
        source = "\n".join(lines) + "\n"
        names = "+".join(mc.name for mc in codecs)
        exec(compile(source, f"<firmware frames {names}>", "exec"), scope)  # noqa: S102
        return scope["run" if run else "path"]

    def _steady_run_lines(self, codecs, scope: dict) -> list[str]:
        """The compiled steady run of a run of frames of ``codecs`` (:mod:`firmware.frame_kernel`),
        as the first statements of its generated path (:meth:`_compile_frame_code`): in
        lockstep, with every checked sensor frame's bytes new, one kernel call decodes the
        run, checks every value (finite, a sensor frame's in range) and stores the values
        of :meth:`_frame_stores`' handlers; then each frame's short branch of its block
        (:meth:`_frame_block`) in Python, its handler's stores left out, and the other
        handlers called with the decoded values. A run the kernel does not call steady
        changes nothing and goes on to the path below. None for a run it does not take
        (a message twice, a frame after the sync, the rig's link cut, an integer beyond
        53 bits)."""
        names = [mc.name for mc in codecs]
        if (
            not codecs or len(set(names)) != len(names) or "Rig_Link_Cut" in names
            or ("Plant_Sync" in names and names[-1] != "Plant_Sync")
        ):  # fmt: skip
            return []
        stores = self._frame_stores()
        layout = SteadyRunLayout(codecs, FREEZE_CHECKED, {k: v[0] for k, v in stores.items()})
        if any(
            kind == FIELD_INT and length > 53
            for kind, length in zip(layout.kinds, layout.fields[:, 3].tolist(), strict=True)
        ):  # fmt: skip
            return []
        scope.update(
            payloads=compile_frames_payloads(codecs)[0], steady_run=steady_run,
            frombuffer=np.frombuffer, uint8=np.uint8, est=self.est, est_last=self.est.last,
            no_last=(None, None), lb_get=self._last_bytes.get, out=layout.out,
            s_offsets=layout.offsets, s_fields=layout.fields, s_spec=layout.spec,
            s_limits=layout.limits, s_factor=layout.factor, fs=self.fs,
        )  # fmt: skip
        n = len(codecs)
        checked = [i for i, mc in enumerate(codecs) if mc.name in FREEZE_CHECKED]
        # a checked frame takes its short branch with new bytes, or with its last bytes
        # again while they have not stood still for FS_FRZ_TMO (_plausible's own test)
        lines = [
            "if not self.realtime:",
            "    d = payloads(frames)",
            "    if d is None:",
            "        return False",
            f"    {', '.join(f'd{i}' for i in range(n))}, = d",
            "    t = self.now_us",
            *(f"    l{i} = lb_get({codecs[i].name!r}, no_last)" for i in checked),
            *(f"    n{i} = l{i}[0] != d{i}" for i in checked),
            "    if (",
            *(f"        (n{i} or not_frozen(l{i}, t)) and" for i in checked),
            "        steady_run(",
            "            frombuffer(b''.join(d), uint8), s_offsets, s_fields, s_spec, s_limits,",
            "            s_factor, est._inputs, self.tensions, out,",
            "        )",
            "    ):",
            "        o = out.tolist()",
            f"        self.counters.frames += {n}",
        ]
        scope["not_frozen"] = self._not_frozen
        body = []
        for i, mc in enumerate(codecs):
            name = mc.name
            body.append(f"# {name}")
            first = layout.index[i]
            # the integers' codes as the Python path's ints (exact: at most 53 bits)
            values = [
                f"int(o[{k}])" if layout.kinds[k] == FIELD_INT else f"o[{k}]"
                for k in range(first, first + len(mc.signals))
            ]
            if name == "Plant_Sync":
                body.append(f"self.on_sync({values[0]}, {values[1]})")
                continue
            if name in FREEZE_CHECKED:
                body += [f"if n{i}:", f"    last_bytes[{name!r}] = (bytes(d{i}), t)"]
                if source := FRAME_SOURCE.get(name):
                    body.append(f"why[{source!r}] = 'silent'")
            body += self.fs.vehicle_frame_hook_source(name, "fs")
            if name in stores:
                body += [line.format(*values) for line in stores[name][1]]
            elif (handler := self._handlers.get(name)) is not None:
                scope[f"handler{i}"], scope["d2r"] = handler[0], math.pi / 180.0
                body.append(f"v{i} = ({', '.join(values)},)")
                body.append(f"handler{i}({handler[1].format(v=f'v{i}')})")
        # the frames' time and the window's dict are the same all through the run: the
        # hooks' assignments of them made once
        once, seen = {"fs.last_vehicle_us = t", "window = fs.window_ids"}, set()
        for line in body:
            if line in once:
                if line in seen:
                    continue
                seen.add(line)
            lines.append(f"        {line}")
        lines.append("        return True")
        return lines

    def _frame_block(self, i: int, mc, scope: dict) -> list[str]:
        """The statements that handle frame ``f{i}`` of message ``mc``, its values the
        tuple ``v{i}`` (the objects they name put into ``scope``): the sync, the link-cut
        switch, or (the vehicle's frames) the range and freeze checks, the failsafes'
        frame hook and the handler."""
        name = mc.name
        if name == "Plant_Sync":
            return ["if not self.realtime:", f"    self.on_sync(int(v{i}[0]), int(v{i}[1]))"]
        if name == "Rig_Link_Cut":
            return ["if self.mavlink is not None:", f"    self.mavlink.set_cut(bool(v{i}[0]))"]
        scope["fs"] = self.fs
        lines = ["t = self.now_us if not self.realtime else int(_monotonic() * 1e6)"]
        handle = self.fs.vehicle_frame_hook_source(name, "fs")  # the failsafes' frame hook
        handler = self._handlers.get(name)
        if handler is not None:
            scope[f"handler{i}"], scope["d2r"] = handler[0], math.pi / 180.0
            handle.append(f"handler{i}({handler[1].format(v=f'v{i}')})")
        if name not in FREEZE_CHECKED:
            return lines + handle
        scope[f"mc{i}"] = mc
        bounds = []
        for j, (lo, hi) in enumerate(zip(mc.minimum, mc.maximum, strict=True)):
            scope[f"_lo{i}_{j}"], scope[f"_hi{i}_{j}"] = lo, hi
            bounds.append((f"_lo{i}_{j}", f"_hi{i}_{j}"))
        in_range = range_test([f"v{i}[{j}]" for j in range(len(bounds))], bounds)  # the codec's
        source = FRAME_SOURCE.get(name)
        lines += [
            f"data = bytes(f{i}.data)",
            f"last = last_bytes.get({name!r})",
            f"if (last is not None and last[0] == data) or not ({in_range}):",
            f"    if plausible(mc{i}, v{i}, data, t):  # the whole check, and its counts",
            *(f"        {line}" for line in handle),
            "else:  # what _plausible does for a frame in range and with new bytes",
            f"    last_bytes[{name!r}] = (data, t)",
        ]
        if source:
            lines.append(f"    why[{source!r}] = 'silent'")
        return lines + [f"    {line}" for line in handle]

    def on_frame(self, msg) -> None:
        self.counters.frames += 1
        entry = self._dispatch.get((msg.arbitration_id, bool(msg.is_extended_id)))
        if (
            entry is None or msg.is_error_frame or msg.is_remote_frame or msg.is_fd
            or len(msg.data) != entry[1] or msg.dlc != entry[1]
        ):  # fmt: skip
            try:
                self.codec.classify(msg)  # raises the frame's error
            except UnknownFrame:
                self.counters.unknown_frames += 1
                self.fs.on_junk_frame()
                return
            except (BadFrame, CanDatabaseError):
                self.counters.bad_frames += 1
                self.fs.on_junk_frame()
                return
        entry[0](msg, entry[2](msg.data))

    def on_frames(self, frames) -> None:
        """:meth:`on_frame` of each of ``frames`` in order (a period's, drained at once):
        the same checks and paths. A run of frames seen before (the same ids in the same
        order: a control period's) is checked and decoded by one generated call
        (:meth:`_run_decoder`), then each frame takes its message's path; a run with a
        frame that is not exactly its message's (junk, a wrong length) goes frame by
        frame, as does every run once :data:`RUN_DECODERS_MAX` kinds are kept."""
        decoder = self._run_decoders.get(tuple(map(_arbitration_id, frames)))
        if decoder is None:
            decoder = self._run_decoder(frames)
        if decoder and decoder(frames):
            return
        counters, get = self.counters, self._dispatch.get
        for msg in frames:
            counters.frames += 1
            entry = get((msg.arbitration_id, bool(msg.is_extended_id)))
            if (
                entry is None or msg.is_error_frame or msg.is_remote_frame or msg.is_fd
                or len(msg.data) != entry[1] or msg.dlc != entry[1]
            ):  # fmt: skip
                counters.frames -= 1  # on_frame counts it again
                self.on_frame(msg)
                continue
            entry[0](msg, entry[2](msg.data))

    def _run_decoder(self, frames):
        """The generated path of a run of frames with the ids of ``frames``
        (:meth:`_compile_frame_code`), kept by their ids; False (kept too) where an id is
        not one message's alone (unknown, or both a standard and an extended message's).
        Nothing is made or kept once :data:`RUN_DECODERS_MAX` runs are: a faulty bus's
        runs are many and seldom seen twice, and go frame by frame."""
        if len(self._run_decoders) >= RUN_DECODERS_MAX:
            return False
        ids = tuple(map(_arbitration_id, frames))
        codecs = [self._by_arbitration_id.get(i) for i in ids]
        decoder = False
        if all(mc is not None for mc in codecs):
            decoder = self._compile_frame_code(codecs, run=True)
        self._run_decoders[ids] = decoder
        return decoder

    def _on_anemometer(self, t_us: int, v) -> None:
        w = v[0]
        if math.isfinite(w):
            self.follower.seed(w)
            self.wind_raw = w
        if math.isfinite(v[1]):
            self.wind_dir_raw = v[1]

    def _on_turntable_heartbeat(self, t_us: int, v) -> None:
        d = self.turntable
        d.state, d.error, d.last_heartbeat_us = int(v[1]), int(v[0]), t_us
        if d.error:
            d.error_seen = d.error

    def _on_heartbeat(self, t_us: int, i: int, v) -> None:
        d = self.drives[i]
        d.state, d.error, d.last_heartbeat_us = int(v[1]), int(v[0]), t_us
        if d.error:
            d.error_seen = d.error
        self.fs.on_heartbeat(i, d.error, t_us)

    def _on_tension(self, t_us: int, i: int, v) -> None:
        w = v[0]
        if math.isfinite(w):
            self.tensions[i] = w
            self.est.on_tension(t_us, i, w)

    def _plausible(self, mc, values, data: bytes, t_us: int) -> bool:
        """A sensor frame is used only if every value is inside its DBC range and the frame
        has not stood still for FS_FRZ_TMO (a real sensor's noise always moves it)."""
        name = mc.name
        source = FRAME_SOURCE.get(name)
        if not mc.in_range_values(*values):  # also NaN
            self.counters.out_of_range += 1
            if source:
                sg, v = mc.out_of_range(values)
                self.sensor_why[source] = f"out of range ({sg} {v:g})"
            return False
        last = self._last_bytes.get(name)
        if last is None or last[0] != data:
            self._last_bytes[name] = (data, t_us)
        elif (frz := self.p["FS_FRZ_TMO"]) > 0 and (t_us - last[1]) * 1e-6 >= frz:
            self.counters.frozen_frames += 1
            if source:
                self.sensor_why[source] = "frozen"
            return False
        if source:
            self.sensor_why[source] = "silent"
        return True

    def _not_frozen(self, last: tuple, t_us: int) -> bool:
        """A sensor frame's bytes the same as its last (``last``: those bytes and their
        time) have not yet stood still for FS_FRZ_TMO at ``t_us`` (:meth:`_plausible`'s
        freeze test, negated)."""
        frz = self.p["FS_FRZ_TMO"]
        return not (frz > 0 and (t_us - last[1]) * 1e-6 >= frz)

    def on_sync(self, t_us: int, counter: int) -> None:
        if counter == self.last_counter:
            self.counters.sync_repeats += 1
            self._send_commands()
            return
        if self.last_counter is not None and counter != (self.last_counter + 1) % (1 << 24):
            self.counters.sync_gaps += 1
        self.last_counter = counter
        self.now_us = t_us
        self.scheduler.tick(t_us)
        # The winch commands go last: the plant steps as soon as it has all three, so every
        # other frame of this tick (drive state requests, clears) must be on the bus first.
        self._send_commands()

    # ------------------------------------------------------------------ tasks
    def _control_task(self, now_us: int) -> None:
        if self.loop_delay_s:
            time.sleep(self.loop_delay_s)
        if self.compiled_control and self._steady_control(now_us):
            if self.realtime:
                self._send_commands()
            return
        self.x_est = self.est.update(now_us, self.dt)
        self.fs.track_lines(*self._drive_track_values(now_us), self.dt)
        if self.autostart and not self.armed and self.est.ready():
            if self.arm() is None:
                self.set_mode(TRACK)
        if self.resumed and not self.resume_reported:
            self._report_resume()
        if self.mode == RECOVER and self.armed:
            # Controlled reel-in: track the lowest altitude of the envelope, level attitude.
            self.target = (self.p["ENV_ALT_MIN"], self.target[1] if self.target else 0.0, 0.0)
        fs = self.fs
        if self.armed and self.mode != STANDBY and fs.enabled and (fs.lock or fs.relieve):
            # Failsafe: winches held (lock), or one line reeled in / paid out (relieve).
            want = np.zeros(3)
            for i, v in fs.relieve.items():
                want[i] = v
            lim = self.p["WNCH_ACC_MAX"] * self.dt
            self.commands = self.commands + np.clip(want - self.commands, -lim, lim)
        elif self.mode in (HOLD, TRACK, RECOVER) and self.armed:
            self._ramp_setpoint()
            x_ctl = self.est.in_base_frame(self.x_est)  # the gains' axes: the base's
            if self.p["WNCH_SPD_LW"] >= 0.0:  # the law's limit scheduled on the wind
                self._apply_speed_limit()
            if self.ctl._ref_feedforward:  # a ramp is the feed-forward's (controller)
                for i, rate in enumerate(self.setpoint_rate):
                    self.ctl.hold_integral(i, rate != 0.0)
            self._wind_dev_used = self._wind_dev()
            u = self.ctl.step(x_ctl, self.setpoint, self._wind_dev_used, self.setpoint_rate)
            self.commands = self._layered(u, x_ctl).astype(np.float64)
        elif self.mode == MANUAL and self.armed:
            lim = self.p["WNCH_ACC_MAX"] * self.dt
            self.commands = self.commands + np.clip(self.manual_rate - self.commands, -lim, lim)
        else:
            lim = self.p["WNCH_ACC_MAX"] * self.dt
            self.commands = self.commands + np.clip(-self.commands, -lim, lim)
        if self.realtime:
            self._send_commands()

    def _load_kernels(self) -> None:
        """The compiled steady run and steady control period loaded (or compiled) now, not
        in the first periods that take them (as the estimator's and the law's kernels are):
        each called once on scratch arrays of the types the flight passes, nothing of the
        firmware's own touched."""
        mc = self.codec.compiled["IMU_Attitude"]
        layout = SteadyRunLayout([mc], FREEZE_CHECKED, {})
        steady_run(np.frombuffer(bytes(mc.length), dtype=np.uint8), layout.offsets,
                   layout.fields, layout.spec, layout.limits, layout.factor,
                   np.zeros(len(self.est._inputs)), np.zeros(3), layout.out)  # fmt: skip
        est, c = self.est, self.ctl
        z3, z33 = np.zeros(3), np.zeros((3, 3))
        law = [a.copy() for a in (c.Kd, c.Kp, c.Ki, c.Ki_pinv, c.C, c.x0, c.u0)]
        law += [c._limits_array().copy(), c.integral.copy(), c.u_prev.copy(), c.Kw.copy(),
                c.integrating_outputs.copy(), c.error.copy(), c.unconstrained.copy(),
                c.limited.copy()]  # fmt: skip
        control_period(
            np.ones(CONSTS_SIZE), np.zeros(len(est._inputs)), np.zeros(len(est._filtered)),
            z3.copy(), np.zeros(2), np.zeros(18), z33, z33.copy(), np.ones(3, dtype=bool), 0.0,
            0.0, 0.0, True, True, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.1, 0.1, self.dt,
            5.0, False, *law, np.zeros(3),
        )  # fmt: skip
        # the layers' kernels too (the governor's step, the hand-back): a governed period
        # in real time must not load them (scratch copies of the governor's arrays)
        g, n = self.governor, self.governor.n
        z = np.zeros(n, dtype=g.dtype)
        governor_step_into(z, z.copy(), z.copy(), z.copy(), False, g._consts.copy(), -1, -1,
                           g.tension_f.copy(), g.tension_mean.copy(), g.tension_slow.copy(),
                           g.floor.copy(), g.cap.copy(), g.active.copy(), z.copy())  # fmt: skip
        hand_back_into(c.u_prev.copy(), c.u_prev.copy(), c.unconstrained.copy(), c.speed_limit,
                       c.dt * c.aw_gain, c.Ki_pinv.copy(), c.integral.copy(),
                       c.u_prev.copy())  # fmt: skip

    def _steady_control(self, now_us: int) -> bool:
        """The control task of a steady period (:mod:`firmware.control_period`): armed,
        holding or tracking, no failsafe holding or relieving the winches, no restart to
        report, the estimator's period steady (:meth:`Estimator.steady_args`), the base at
        encoder zero, neither feed-forward, the governor, the stall guard, the
        wind-scheduled speed limit nor the altitude acceleration limit in use. Then the
        task's steps (the drive tracking, the estimate, the ramp under the pitch ceiling
        and the leash, the law) with the arithmetic in one compiled call, the same
        operations in the same order (the drive tracking, which reads nothing the
        estimator writes, before it); False, with nothing done, for any other period (the
        task in Python then)."""
        p, fs, ctl, est = self.p, self.fs, self.ctl, self.est
        mode = self.mode
        if not (
            self.armed and (mode == HOLD or mode == TRACK) and self.setpoint is not None
            and self.target is not None and not (self.resumed and not self.resume_reported)
            and not (fs.enabled and (fs.lock or fs.relieve)) and est.base_turn == 0.0
            and self._steady_parameters() and ctl.n_y == 3
            and not (ctl._feedforward or ctl._ref_feedforward)
        ):  # fmt: skip
            return False
        rates = self._ramp_rates()
        if self._alt_accel > 0.0:
            return False
        args = est.steady_args(now_us, self.dt) if est.compiled else None
        if args is None:
            return False
        dt = self.dt
        fs.track_lines(*self._drive_track_values(now_us), dt)
        target = self._pitch_limited(fs.target(self.target))
        sp, sp_rate = self.setpoint, self.setpoint_rate
        commands = np.empty(3)
        *res, m0, m1, m2, self._alt_speed, held, notice, lag, alpha = control_period(
            *args, sp[0], sp[1], sp[2], float(target[0]), float(target[1]), float(target[2]),
            rates[0], rates[1], rates[2], dt, p["CTL_ALT_LEASH"], self.alt_leash_held, ctl.Kd,
            ctl.Kp, ctl.Ki, ctl.Ki_pinv, ctl.C, ctl.x0, ctl.u0, ctl._limits_array(),
            ctl.integral, ctl.u_prev, ctl.Kw, ctl.integrating_outputs, ctl.error,
            ctl.unconstrained, ctl.limited, commands,
        )  # fmt: skip
        self.x_est = est.steady_done(res)
        self.alt_leash_held = held
        if notice:  # _alt_leashed's, as it says it
            leash = p["CTL_ALT_LEASH"]
            self.event(f"altitude ramp waits: the vehicle {abs(lag):.1f} m behind its "
                       f"set-point (CTL_ALT_LEASH {leash:g} m)", "notice")  # fmt: skip
        sp_rate[0], sp_rate[1], sp_rate[2] = m0 / dt, m1 / dt, m2 / dt
        sp[0] += m0
        sp[1] += m1
        sp[2] += m2
        ctl.integrating = float(alpha)
        self.commands = commands
        return True

    def _steady_parameters(self) -> bool:
        """The parameters' part of :meth:`_steady_control`'s test: neither the
        wind-scheduled speed limit, the wind feed-forward, the governor nor the stall guard
        in use. Made again when a parameter has changed (``ParamStore.version``; every call
        for parameters without one), as :meth:`_ramp_rates`."""
        p = self.p
        version = getattr(p, "version", None)
        if version is None or version != self._steady_key:
            self._steady_params = (
                p["WNCH_SPD_LW"] < 0.0 and not p["CTL_WIND_FF"] > 0 and not p["TG_ENABLE"]
                and p["SG_PITCH"] < 0.0 and not p["PG_ENABLE"]
            )  # fmt: skip
            self._steady_key = version
        return self._steady_params

    def _layered(self, u_law, x_ctl):
        """The law's commands through the layers in force, in turn: the stall guard, the
        predictive command governor, the minimum-tension governor. The law's integral is
        told once what is finally sent (``hand_back``): told once per layer, a line two
        layers changed would be bled twice, (s1 - u_s) + (s2 - u_s) in place of s2 - u_s.
        With TG_HANDBACK 0 it is told what the layers before the governor sent."""
        p = self.p
        u = u_law
        if p["SG_PITCH"] >= 0.0:
            u = stall_guard(u, self.x_est[THETA], p["SG_PITCH"], p["SG_GAIN"],
                            self.ctl.speed_limit)  # fmt: skip
        if self.predictive is not None:
            u = self._predicted(u, x_ctl)
        sent = self._governed(u)
        told = sent if p["TG_HANDBACK"] else u  # (TG_ENABLE 0: sent is u)
        if told is not u_law:
            hand_back(self.ctl, u_law, told)
        return sent

    def _predicted(self, u, x_ctl):
        """The commands through the predictive command governor (PG_ENABLE 1;
        ``firmware/predictive_governor.py``). It predicts from the law's state of this
        period; the integral is told what is sent by :meth:`_layered`."""
        w = getattr(self, "wind_raw", None)
        previewed = None if w is None or self.wind_f is None else w - self.wind_f
        return self.predictive.step(u, self.ctl, x_ctl, self.setpoint, self._wind_dev_used,
                                    self.tensions, self.commands, self.wind_f,
                                    previewed)  # fmt: skip

    def _governed(self, u):
        """The commands through the minimum-tension governor (TG_ENABLE 1; 0: untouched).
        The integral is told what is sent by :meth:`_layered`."""
        if not self.p["TG_ENABLE"]:
            return u
        planned = None
        if self.p["TG_PLAN"] and self.ctl._ref_feedforward and any(self.setpoint_rate):
            # The ramp's own pay-out (the reference feed-forward's Kv dr/dt): a climb the
            # operator asked for is not held to the tension margin, the gusts' share is.
            planned = self.ctl.ramp_feedforward(self.setpoint_rate)
        return self.governor.step(u, self.tensions, self.commands, self.wind_f, planned)

    def resume_in_flight(self) -> None:
        """This process replaces one that ended in flight: start disarmed (the default
        anyway), never autostart, and say what the drives are doing once they are heard."""
        self.resumed = True
        self.autostart = False

    def _report_resume(self) -> None:
        """Once every drive's heartbeat and the estimator are in: tell the operator the
        drives' states and line lengths, then arm and HOLD if FS_RESTART_ARM allows."""
        if not self.est.ready() or any(d.last_heartbeat_us is None for d in self.drives):
            return
        self.resume_reported = True
        drives = ", ".join(
            f"winch {i + 1} state {d.state} error 0x{d.error:x} line {self.x_est[LU0 + i]:.1f} m"
            for i, d in enumerate(self.drives)
        )
        auto = self.p["FS_RESTART_ARM"] == 1
        self.event(
            f"restarted in flight: {drives}; "
            + ("FS_RESTART_ARM 1: arming, HOLD" if auto else "disarmed: arm to resume"),
            "warning",
        )
        if auto and self.arm() is None:
            self.set_mode(HOLD)

    def _ramp_setpoint(self):
        if self.setpoint is None:
            self.setpoint = list(self.measured_outputs())
        if self.target is None:
            self.target = tuple(self.setpoint)
        target = self._pitch_limited(self.fs.target(self.target))
        rates = self._ramp_rates()
        sp, sp_rate, dt = self.setpoint, self.setpoint_rate, self.dt
        # the altitude: eased in and out with CTL_ALT_ACC, held by the leash
        if self._alt_accel > 0.0:
            move, self._alt_speed = shaped_step(sp[0], self._alt_speed, target[0], rates[0],
                                                self._alt_accel, dt)  # fmt: skip
        else:
            step = rates[0] * dt
            move = max(-step, min(step, target[0] - sp[0]))
            self._alt_speed = move / dt  # kept for a limit the wind schedule may turn on mid-climb
        move = self._alt_leashed(move)
        if move == 0.0:
            self._alt_speed = 0.0  # held by the leash: it starts again from rest
        sp_rate[0] = move / dt  # the reference feed-forward's rate
        sp[0] += move
        for i in (1, 2):  # pitch and roll
            step = rates[i] * dt
            move = max(-step, min(step, target[i] - sp[i]))
            sp_rate[i] = move / dt
            sp[i] += move

    def _alt_leashed(self, move: float) -> float:
        """The altitude ramp's step, or 0 while the vehicle lags the set-point by more than
        CTL_ALT_LEASH m in the ramp's direction (ArduPilot's position controllers keep
        their target within a leash of the vehicle, for the same reason): a climb that
        the wind does not let the shroud make would otherwise run the set-point away, and
        the altitude integral with it, which at 10 m/s pitched the shroud to 28 deg (6 h
        soak, seed 2). A notice when the ramp starts waiting."""
        leash = self.p["CTL_ALT_LEASH"]
        if move == 0.0 or leash <= 0.0:
            self.alt_leash_held = False  # the ramp is done (or the leash off)
            return move
        lag = self.setpoint[0] - float(-self.x_est[ZD])
        if lag * move > 0.0 and abs(lag) > leash:
            if not self.alt_leash_held:
                self.alt_leash_held = True
                self.event(f"altitude ramp waits: the vehicle {abs(lag):.1f} m behind its "
                           f"set-point (CTL_ALT_LEASH {leash:g} m)", "notice")  # fmt: skip
            return 0.0
        if abs(lag) < 0.5 * leash:
            # One notice a wait: in turbulence the lag hovers about the leash (the 6 h
            # soaks, seeds 2 and 3, sent 9,000-40,000 of them without this hysteresis).
            self.alt_leash_held = False
        return move

    def _ramp_rates(self) -> tuple[float, float, float]:
        """(CTL_ALT_RAMP, the attitude ramp in rad/s twice), and the altitude acceleration
        limit into ``_alt_accel``, both at the wind in force where the shaping is scheduled
        (:func:`shaping_at`); made again when a parameter has changed
        (``ParamStore.version``; every call for parameters without one) or, scheduled,
        the wind."""
        p = self.p
        version = getattr(p, "version", None)
        key = (version, self.wind_f if self._shaping_scheduled else None)
        if version is None or key != self._ramp_key:
            self._shaping_scheduled = p["CTL_ALT_ACC_HW"] >= 0.0 or p["CTL_ATT_RAMP_HW"] >= 0.0
            self._alt_accel, att_deg = shaping_at(p, self.wind_f)
            att = math.radians(att_deg)
            self._ramp = (p["CTL_ALT_RAMP"], att, att)
            self._ramp_key = (version, self.wind_f if self._shaping_scheduled else None)
        return self._ramp

    def _apply_speed_limit(self) -> None:
        """The law's and the governor's line speed limit at the wind in force
        (:func:`line_speed_limit`), set again when it has changed."""
        c = self.ctl
        limit = c.dtype.type(line_speed_limit(self.p, self.wind_f))
        if limit != c.speed_limit:
            c.speed_limit = limit
            self.governor.speed_limit = self.governor.dtype.type(limit)
            if self.predictive is not None:
                self.predictive.speed_limit = float(limit)

    def _pitch_ceiling(self) -> float:
        """:func:`pitch_ceiling` at the wind in force, made again when the wind or a
        parameter has changed (as :meth:`_ramp_rates`)."""
        version = getattr(self.p, "version", None)
        key = (version, self.wind_f)
        if version is None or key != self._ceiling_key:
            self._ceiling, self._ceiling_key = pitch_ceiling(self.p, self.wind_f), key
        return self._ceiling

    def _pitch_limited(self, target):
        """The target with its pitch below the wind's ceiling (the operator's set-point is
        kept, and followed again when the wind drops); a notice when the limit starts and
        when it lifts."""
        ceiling = self._pitch_ceiling()
        alt, pitch, roll = target
        if pitch > ceiling:
            if not self.pitch_limited:
                self.pitch_limited = True
                # Without a wind reading the ceiling is ENV_PITCH_MAX, which a target armed
                # from the measured attitude can still exceed.
                at = "no wind reading" if self.wind_f is None else f"{self.wind_f:.1f} m/s wind"
                self.event(
                    f"pitch limited to {math.degrees(ceiling):.1f} deg at {at} "
                    f"(set-point {math.degrees(pitch):.1f} deg kept)",
                    "warning",
                )
            return (alt, ceiling, roll)
        if self.pitch_limited and pitch <= ceiling - PITCH_LIMIT_HYST:
            self.pitch_limited = False
            self.event(f"pitch limit lifted: following {math.degrees(pitch):.1f} deg", "notice")
        return target

    def _send_commands(self):
        idle, mpr = self.fs.idle_winches, self.metres_per_rev
        # Python floats of the float64 commands: the same quotients as numpy's scalars
        v0, v1, v2 = self.commands.tolist()
        if not (self.armed and self.mode != STANDBY):
            v0 = v1 = v2 = 0.0
        elif idle:  # a winch a failsafe idles is sent 0
            v0, v1, v2 = (0.0 if 0 in idle else v0, 0.0 if 1 in idle else v1,
                          0.0 if 2 in idle else v2)  # fmt: skip
        sent = self._sent = (v0, v1, v2)  # as the drive-tracking inputs take them
        lss = self.line_speed_sent  # item by item: a third of a slice's time from a tuple
        lss[0], lss[1], lss[2] = sent
        # the three Set_Input_Vel frames (Input_Vel, Input_Torque_FF) in one generated call
        frames = self._input_vel_frames([v0 / mpr, 0.0, v1 / mpr, 0.0, v2 / mpr, 0.0])
        send_all = getattr(self.bus, "send_all", None)  # a bus that sends several at once
        if send_all is not None:
            send_all(frames)
        else:
            for m in frames:
                self.bus.send(m)
        self.counters.commands_sent += 3

    def _drive_task(self, now_us: int) -> None:
        for i, d in enumerate(self.drives):
            if not self.armed or d.last_heartbeat_us is None:
                continue
            if not d.error:
                d.last_clear_us = None
            if d.error:
                # Clear, at most every CLEAR_RETRY_US; tell the operator once per episode.
                if d.last_clear_us is None or now_us - d.last_clear_us >= CLEAR_RETRY_US:
                    self.bus.send(self.codec.encode(f"Winch{i + 1}_Clear_Errors", {"Identify": 0}))
                    if d.last_clear_us is None:
                        self.event(f"winch {i + 1}: error 0x{d.error:x}, clearing", "warning")
                    d.last_clear_us = now_us
            elif i in self.fs.idle_winches:
                if d.state == AXIS_STATE_CLOSED_LOOP_CONTROL:
                    self._request_axis_state(i, AXIS_STATE_IDLE)
            elif d.state != AXIS_STATE_CLOSED_LOOP_CONTROL:
                self._request_axis_state(i, AXIS_STATE_CLOSED_LOOP_CONTROL)
        if not self.armed:
            for i, d in enumerate(self.drives):
                if d.state == AXIS_STATE_CLOSED_LOOP_CONTROL:
                    self._request_axis_state(i, AXIS_STATE_IDLE)

    def _turntable_task(self, now_us: int) -> None:
        """Point the base into the wind (:mod:`firmware.turntable`): closed loop while
        armed and ``TT_ENABLE``, idle (brake on) otherwise; errors cleared as the winches'.
        Its Set_Input_Vel goes on the bus now, before the tick's winch commands, so the
        plant has it when it steps."""
        d, dt = self.turntable, 1.0 / TURNTABLE_RATE_HZ
        if self.wind_dir_raw is not None:
            self.pointer.observe(self.wind_dir_raw, dt)
        if d.last_heartbeat_us is None or self.est.last_turntable_us is None:
            return  # no turntable on this bus
        if not (self.armed and self.p["TT_ENABLE"]):
            self.pointer.stop()
            if d.state == AXIS_STATE_CLOSED_LOOP_CONTROL:
                self._request_turntable_state(AXIS_STATE_IDLE)
            return
        if not d.error:
            d.last_clear_us = None
        elif d.last_clear_us is None or now_us - d.last_clear_us >= CLEAR_RETRY_US:
            self.bus.send(self.codec.encode(turntable_message("Clear_Errors"), {"Identify": 0}))
            if d.last_clear_us is None:
                self.event(f"turntable: error 0x{d.error:x}, clearing", "warning")
            d.last_clear_us = now_us
        if d.error or d.state != AXIS_STATE_CLOSED_LOOP_CONTROL:
            self.pointer.stop()  # the ring is braked: a move restarts from rest
            if not d.error and d.state != -1:
                self._request_turntable_state(AXIS_STATE_CLOSED_LOOP_CONTROL)
        hold = self.fs.enabled and self.fs.lock
        rate = self.pointer.step(self.est.base_heading_deg, dt, hold=hold)
        rps = turn_rate_to_motor_rps(rate, self.p["TT_GEAR"])
        self.bus.send(self.codec.frame(self._tt_input_vel, rps, 0.0))

    def _request_turntable_state(self, state: int) -> None:
        msg = self.codec.encode(
            turntable_message("Set_Axis_State"), {"Axis_Requested_State": state}
        )
        self.bus.send(msg)
        self.turntable.state = -1  # requested; the next heartbeat says whether it took

    def _request_axis_state(self, i: int, state: int) -> None:
        self.bus.send(
            self.codec.encode(f"Winch{i + 1}_Set_Axis_State", {"Axis_Requested_State": state})
        )
        self.drives[i].state = -1  # requested; the next heartbeat says whether it took

    def _gc_task(self, now_us: int) -> None:
        """Collect garbage in the task table's lowest-priority slot when the loop has
        turned the automatic collector off (:meth:`collector_in_task_table`)."""
        if self._gc_in_table:
            gc.collect()

    @contextlib.contextmanager
    def collector_in_task_table(self):
        """Python's garbage collector out of the loop's way, for the duration.

        The automatic collector starts whenever enough objects have been allocated, so a
        collection of the older generations (milliseconds) can land in any task, the
        control task's included. Here, after start-up, everything alive so far is frozen
        (``gc.freeze``: never scanned again), the automatic collector is off, and the
        "gc" task collects the young objects once a second, last in its tick, where its
        time is counted against its own budget. Reference counting still frees nearly
        everything at once; only reference cycles wait for the slot.
        """
        enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        self._gc_in_table = True
        try:
            yield
        finally:
            self._gc_in_table = False
            gc.unfreeze()
            if enabled:
                gc.enable()

    def _failsafe_task(self, now_us: int) -> None:
        self._apply_failsafe(self.fs.step(self._failsafe_inputs(now_us)))

    def _failsafe_inputs(self, now_us: int) -> FailsafeInputs:
        """The snapshot the failsafe rules read (:class:`firmware.failsafe.FailsafeInputs`)."""
        est = self.est
        d0, d1, d2 = self.drives
        return FailsafeInputs.of(
            now_us=now_us,
            sensor_age_s=est.health(now_us),
            sensor_why=dict(self.sensor_why),
            drive_heartbeat_us=(d0.last_heartbeat_us, d1.last_heartbeat_us, d2.last_heartbeat_us),
            drive_error_seen=(d0.error_seen, d1.error_seen, d2.error_seen),
            tensions=tuple(map(float, self.tensions)),
            # the same differences as element by element (IEEE subtraction)
            line_slip_m=tuple((est.len_correction - est.len_correction_ref).tolist()),
            wind_raw=getattr(self, "wind_raw", None),
            alt_innov=est.alt_innov,
            att_innov=est.att_innov,
            gcs_lost=self.mavlink is not None and bool(self.mavlink.gcs_lost),
            setpoint=None if self.setpoint is None else tuple(self.setpoint),
        )

    def _drive_track_values(self, now_us: int) -> tuple:
        """What the failsafes' drive-tracking monitor reads each control tick: the fields of
        a :class:`~firmware.failsafe.DriveTrackInputs` but its time (armed, drive_state,
        encoder_age_s, line_speed, line_speed_sent), as
        :meth:`~firmware.failsafe.FailsafeManager.track_lines` takes them (no snapshot
        made)."""
        est, mpr = self.est, self.metres_per_rev
        v0, v1, v2 = est.enc_vel.tolist()  # Python floats: the same products
        d0, d1, d2 = self.drives
        return (self.armed, (d0.state, d1.state, d2.state), est.encoder_ages(now_us),
                (v0 * mpr, v1 * mpr, v2 * mpr), self._sent)  # fmt: skip

    def _apply_failsafe(self, actions: FailsafeActions) -> None:
        """Apply what a failsafe step decided (events, target, estimator fallbacks, the
        HEARTBEAT's failsafe, a bumpless restart), in the order the manager derived it."""
        for text, severity in actions.events:
            self.event(text, severity)
        if actions.target is not None:
            self.target = actions.target
        if actions.derived:
            est = self.est
            est.att_fallback = actions.att_fallback
            est.alt_fallback = actions.alt_fallback
            est.gnss_fallback = actions.gnss_fallback
            self.failsafe = actions.failsafe
        if actions.resume is not None:
            self.resume_after_failsafe(from_measured=actions.resume)

    def resume_after_failsafe(self, from_measured: bool = True) -> None:
        """The winches were held by a failsafe: restart the PI from the commands now, and
        (``from_measured``) the set-point ramp from the measured outputs (no error step)."""
        if self.armed and self.mode in (HOLD, TRACK, RECOVER):
            if from_measured:
                self.setpoint = self._within_envelope(self.measured_outputs())
            self._bumpless()

    def _within_envelope(self, outputs) -> list:
        """Outputs (altitude m, pitch rad, roll rad) clamped to the set-points the firmware
        accepts now: altitude in [ENV_ALT_MIN, ENV_ALT_MAX], pitch in [ENV_PITCH_MIN, the
        wind's ceiling], roll within ENV_ROLL_MAX, or level where roll set-points are off.
        After a lock in a gust the vehicle can be far outside (25 deg pitch, 17 deg roll):
        a ramp restarted there holds the upset, where the gains were never designed."""
        p = self.p
        alt, pitch, roll = (float(v) for v in outputs)
        alt = min(max(alt, p["ENV_ALT_MIN"]), p["ENV_ALT_MAX"])
        pitch = min(max(pitch, math.radians(p["ENV_PITCH_MIN"])), self._pitch_ceiling())
        roll_ok = p["CTL_ENABLE_ROLL"] and self.roll_controlled()
        roll_max = math.radians(p["ENV_ROLL_MAX"]) if roll_ok else 0.0
        return [alt, pitch, min(max(roll, -roll_max), roll_max)]

    def _mission_task(self, now_us: int) -> None:
        while self.mission and self.mission[0][0] * 1e6 <= now_us:
            t, alt, pitch, roll = self.mission.pop(0)
            why = self.set_target(alt, pitch, roll)
            if why:
                self.event(f"mission set-point at {t:g} s refused: {why}", "warning")

    def _schedule_task(self, now_us: int) -> None:
        w = getattr(self, "wind_raw", None)
        if w is None:
            return
        # a schedule over wind and pitch follows the pitch set-point in force (ramped)
        pitch = self.setpoint[1] if self.setpoint is not None else None
        k, kp, ki, x0 = self.follower.update(w, pitch)  # the task runs at SCHEDULE_PERIOD
        self.ctl.set_gains(k, kp, ki, x0)
        if self.p["CTL_WIND_FF"] > 0:  # Kw = f Kd dx0/dw (firmware.controller)
            self.ctl.set_feedforward(wind_feedforward_gain(
                k, self.schedule.x0_slope(self.wind_f, pitch), self.p["CTL_WIND_FF"]))  # fmt: skip
        if self.p["CTL_REF_FF"] > 0:  # Ka, Kv made offline per point (firmware.controller)
            f = self.p["CTL_REF_FF"]
            ka, kv = self.schedule.reference_gains(self.wind_f, pitch)
            self.ctl.set_reference_feedforward(f * ka, f * kv)
        elif self.ctl._ref_feedforward:  # turned off in flight
            self.ctl.set_reference_feedforward(np.zeros((3, 3)), np.zeros((3, 3)))

    def _wind_dev(self) -> float:
        """The low-passed anemometer reading minus the schedule's wind, m/s (0 without a
        reading or with the feed-forward off): the feed-forward's input."""
        w = getattr(self, "wind_raw", None)
        if w is None or self.wind_f is None or not self.p["CTL_WIND_FF"] > 0:
            return 0.0
        a = lowpass_coefficient(self.dt, self.p["CTL_WIND_FF_TC"])
        self._wind_ff = w if getattr(self, "_wind_ff", None) is None else (
            self._wind_ff + a * (w - self._wind_ff))  # fmt: skip
        return self._wind_ff - self.wind_f

    def _log_task(self, now_us: int) -> None:
        if now_us - self._log_flushed_us >= 1_000_000:
            self._log_flushed_us = now_us
            self._write_log_rows()
            self.log_file.flush()  # a killed process leaves its log up to the last second
        sp = self.setpoint or (math.nan,) * 3
        x = self.x_est.tolist()  # the estimate's floats at once: measured_outputs, the lines
        # the row's values now, its text with the second's other rows at the flush (in
        # lockstep; in real time at once, no second's formatting in one tick's task)
        self._log_rows.append(
            (
                now_us * 1e-6, self.mode, int(self.armed), sp[0], sp[1], sp[2],
                -x[ZD], x[THETA], x[PHI], *self.commands.tolist(), self.follower.wind_f or 0.0,
                *x[LINE_LENGTHS],
            )
        )  # fmt: skip
        if self.realtime:
            self._write_log_rows()

    def _write_log_rows(self) -> None:
        """The log rows kept since the last flush into the file, formatted together (the
        same bytes as one write a row)."""
        rows = self._log_rows
        if len(rows) >= LOG_ROWS_COMPILED:  # a second's (lockstep): log_text, byte for byte
            self.log_file.write(format_rows(rows, LOG_DECIMALS, LOG_ROW))
        elif rows:  # real time: each tick's row (one compiled call would cost more)
            self.log_file.write("".join([LOG_ROW % row for row in rows]))
        rows.clear()

    # ------------------------------------------------------------------ loops
    def run_lockstep(self, stop=lambda: False, idle_timeout_s: float | None = None) -> None:
        """Serve the bus until ``stop()``; returns after ``idle_timeout_s`` of silence.

        Simulated time stands still without sync frames, so a bus silent for FS_BUS_TMO of
        wall time once frames have come raises "CAN bus silent" on the wall clock (the
        plant process or the bus is gone); frames again clear it before the next tick.
        """
        with self.collector_in_task_table():
            self._serve_lockstep(stop, idle_timeout_s)

    def _serve_lockstep(self, stop, idle_timeout_s) -> None:
        idle = 0.0
        wait = min(0.2, self.p["FS_BUS_TMO"] / 4)  # detection within FS_BUS_TMO + wait
        while not stop():
            msg = self.bus.recv(timeout=wait)
            if msg is None:
                idle += wait
                if self.fs.last_vehicle_us is not None and idle > self.p["FS_BUS_TMO"]:
                    inputs = self._failsafe_inputs(self.now_us)
                    self._apply_failsafe(self.fs.bus_lost_wall(inputs, idle))
                if idle_timeout_s is not None and idle >= idle_timeout_s:
                    return
                continue
            if self.fs.wall_lost:
                inputs = self._failsafe_inputs(self.now_us)
                self._apply_failsafe(self.fs.bus_back_wall(inputs, idle))
            idle = 0.0
            self.on_frame(msg)

    def run_realtime(self, stop=lambda: False, duration_s: float | None = None) -> None:
        """Paced by the monotonic clock; missed deadlines are counted by the scheduler.
        The process runs under ``SCHED_FIFO`` at ``SCHED_RT_PRIO`` meanwhile
        (:mod:`firmware.realtime_priority`), as ArduPilot's Linux main loop does."""
        with (
            realtime_policy(self.p["SCHED_RT_PRIO"], self.event) as policy,
            cpu_latency_request(self.p["SCHED_CPU_LAT"], self.event) as latency,
            self.collector_in_task_table(),
        ):
            self.scheduler_policy = policy
            self.cpu_latency = latency
            self._serve_realtime(stop, duration_s)

    def _wait_for_first_frame(self, stop) -> None:
        """Real time: wait up to ``SCHED_BOOT_WAIT`` for the bus's first frame (handled
        as the loop handles frames) before the loop's clock starts. Started at once the
        first ticks met a plant process still starting on the same cores: the control
        task ran 0.2-0.3 ms of CPU in 4 ms of wall time."""
        end = time.monotonic() + self.p["SCHED_BOOT_WAIT"]
        while not stop() and (left := end - time.monotonic()) > 0:
            msg = self.bus.recv(timeout=min(left, 0.1))
            if msg is not None:
                self.on_frame(msg)
                return

    def _serve_realtime(self, stop, duration_s) -> None:
        period_ns = int(1e9 / self.rate)
        self._wait_for_first_frame(stop)
        t0 = time.monotonic_ns()
        k = 0
        while not stop():
            due = t0 + k * period_ns
            # Drain what is queued even when the loop is behind (no wait then): a late loop
            # must still read its sensors, and a socket left unread drops frames.
            for _ in range(256):
                msg = self.bus.recv(0)
                if msg is None:
                    break
                self.on_frame(msg)
            while (now := time.monotonic_ns()) < due:
                msg = self.bus.recv(timeout=(due - now) * 1e-9)
                if msg is not None:
                    self.on_frame(msg)
            self.now_us = (now - t0) // 1000
            self.scheduler.tick(self.now_us, due_us=(due - t0) // 1000)
            k += 1
            if duration_s is not None and k * self.dt >= duration_s:
                return

    def close(self) -> None:
        if self.log_file:
            self._write_log_rows()
            self.log_file.close()
            self.log_file = None

    def status(self) -> dict:
        c = self.counters
        out = {
            "mode": MODE_NAMES[self.mode],
            "armed": self.armed,
            "frames": c.frames,
            "unknown_frames": c.unknown_frames,
            "bad_frames": c.bad_frames,
            "sync_repeats": c.sync_repeats,
            "sync_gaps": c.sync_gaps,
            "estimator_rejected": self.est.rejected,
            "out_of_range": c.out_of_range,
            "frozen_frames": c.frozen_frames,
            "failsafes": self.fs.status(),
            "scheduler": {
                **self.scheduler.report(),
                "policy": self.scheduler_policy,
                "cpu_latency": self.cpu_latency,
            },  # fmt: skip
            "events": [(t * 1e-6, s, m) for t, s, m in c.events],
        }
        if self.mavlink is not None:
            out["mavlink"] = self.mavlink.status()
        return out

    def on_param_set(self, name: str) -> str | None:
        """A parameter was changed by the operator: apply what can change in flight; say
        what only takes effect at the next start. Raises ``ParameterError`` for a value the
        others do not allow (the link then puts the old value back and applies it)."""
        p = self.p
        # (a low-wind limit, WNCH_SPD_LW >= 0, is set again over these at the next tick)
        if name.startswith("TG_") or name in ("WNCH_SPD_MAX", "WNCH_SPD_LW"):
            self.governor = TensionGovernor.from_params(p, self.dt)
        if name.startswith("PG") or name in ("WNCH_SPD_MAX", "WNCH_ACC_MAX"):
            try:
                self.predictive = PredictiveGovernor.from_params(p, self.dt)
            except ValueError as exc:  # PG_ENABLE 1 without a model: refused, not applied
                raise ParameterError(str(exc)) from None
        if name in ("WNCH_SPD_MAX", "WNCH_SPD_LW", "WNCH_ACC_MAX", "CTL_AW_GAIN"):
            c = self.ctl
            c.speed_limit = c.dtype.type(p["WNCH_SPD_MAX"])
            c.accel_limit = c.dtype.type(p["WNCH_ACC_MAX"])
            c.max_delta = c.dtype.type(p["WNCH_ACC_MAX"] * self.dt)
            c.aw_gain = c.dtype.type(p["CTL_AW_GAIN"])
            return None
        if name.startswith("SCH"):
            self.follower.schedule = GainSchedule(p)
            self._schedule_task(self.now_us)
            return None
        if name in ("WNCH_DRUM_R", "WNCH_GEAR"):
            self.metres_per_rev = 2.0 * math.pi * p["WNCH_DRUM_R"] / p["WNCH_GEAR"]
            return None
        if name == "SCHED_LOOP_RATE":
            return f"{name} takes effect at the next start"
        return None
