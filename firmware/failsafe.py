"""Failsafes: a detection rule, an action and a recovery rule for each fault (the README's
failsafe table is this module's ``RULES``, in words).

The manager runs as the ``failsafe`` task (20 Hz) of the flight controller. Each rule has a
condition evaluated on what the firmware itself sees (frame ages, drive heartbeats, load
cells, the estimator's innovations, the ground link); it is *detected* once the condition
has held for the rule's persistence time, and *recovered* once it has been false for
``FS_RECOV_S``. Detection and recovery are flight-controller events (a critical STATUSTEXT,
a warning for the advisory rules); while any non-advisory rule is active the HEARTBEAT's
system status is CRITICAL (``fc.failsafe`` holds the most severe one's name).

Actions, most severe first (the active rule of highest rank decides):

``lock``
    Every winch command ramps to zero (the drives hold the drums; the taut tripod is stable
    with the winches held, see ``lta design``); a drive that is itself at fault is also
    sent to IDLE, where its brake holds. On recovery the PI restarts bumplessly.
``relieve``
    While the tension is out of band, the slack tether is reeled in (the overloaded one
    paid out) at ``FS_TENS_SPD``, the other two winches hold.
``descend``
    The altitude target becomes ``FS_ALT_SAFE`` (pitch kept, roll levelled); at recovery
    the vehicle holds the altitude it has reached (the operator commands the climb).
``hold``
    The set-point in force when the rule fired is held; operator set-points are accepted
    and take effect at recovery.
``fallback``
    The estimator replaces the failed sensor by an estimate from the others (see
    ``firmware/estimator.py``); the flight goes on.
``warn``
    Advisory: the operator is told, nothing changes.

With ``FS_ENABLE`` 0 the rules still detect and report, but take no action.

Inputs and outputs are explicit, as a PX4 library beside its module: the flight controller
builds a :class:`FailsafeInputs` snapshot each failsafe tick (and a
:class:`DriveTrackInputs` each control tick), reports frames through the frame hooks, and
applies the :class:`FailsafeActions` the manager returns; the manager's own state (``lock``,
``relieve``, ``idle_winches``, :meth:`FailsafeManager.target`) is what the control task
reads. No bus and no flight controller are needed to test it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .can.database import AXIS_STATE_CLOSED_LOOP_CONTROL

ACTION_RANK = {"lock": 5, "relieve": 4, "descend": 3, "hold": 2, "fallback": 1, "warn": 0}
FAST_FRAMES = (
    "IMU_Attitude", "IMU_Rates", "IMU_Accel", "GNSS_Altitude", "GNSS_Position",
    "GNSS_Velocity", "LoadCell1", "LoadCell2", "LoadCell3", "Winch1_Get_Encoder_Estimates",
    "Winch2_Get_Encoder_Estimates", "Winch3_Get_Encoder_Estimates",
)  # fmt: skip
#: frames of the sensors (not the drives' encoders, which rest on a braked drum) whose
#: bytes never stand still on a real vehicle: unchanged for FS_FRZ_TMO means frozen.
FREEZE_CHECKED = frozenset(FAST_FRAMES[:9]) | {"Anemometer"}
TRACK_LEAK_S = 5.0  # s: the winch tracking integral forgets old errors (drive lag, noise)
#: A rule that is blind while its own action holds (a drive's tracking: with the winches
#: locked the line follows its zero command whether the drive is stalled or not) clears
#: after FS_RECOV_S of nothing seen, i.e. of nothing to see. Each detection within
#: RETRIP_WINDOW_S of its last clear doubles the next wait (FS_RECOV_S x 2^n, n at most
#: RETRIP_MAX_DOUBLINGS): every retry moves the two good winches against a stalled third
#: for the second it takes to see the stall again. Flown (6 h soak, seed 2, 12 m/s at
#: scale 1), three 3 s locks and two retries in one 10 s stall pitched the shroud from 6 to
#: 25 deg and it was lost.
RETRIP_WINDOW_S = 30.0
RETRIP_MAX_DOUBLINGS = 4
ANEMOMETER_TMO_S = 3.0  # s: the anemometer sends at 10 Hz and the schedule is slow
PERIOD_US = 50_000  # the task's period, 20 Hz


def rule_table() -> dict[str, str]:
    """Every rule's name and action (the README's table), without a flight controller."""
    manager = FailsafeManager.__new__(FailsafeManager)
    return {r.name: r.action for r in manager._rules()}


@dataclass(frozen=True)
class FailsafeInputs:
    """What the rules read at one failsafe tick, as the flight controller sees it.

    Attributes
    ----------
    now_us : the tick's time, us
    sensor_age_s : estimator input -> seconds since its last good frame (inf: never)
    sensor_why : estimator input -> why it is failing ("silent", "frozen", "out of range")
    drive_heartbeat_us : per winch, time of its drive's last heartbeat (None: never)
    drive_error_seen : per winch, the last non-zero error word its drive reported
    tensions : per tether, the load cell's last reading, N
    line_slip_m : per tether, the line-length correction's jump beyond its slow reference, m
    wind_raw : the anemometer's last mean wind, m/s (None: no reading yet)
    alt_innov : the estimator's last altimeter innovation, m
    att_innov : the estimator's last attitude innovation, rad
    gcs_lost : the MAVLink link's ground-link watchdog has fired
    setpoint : the ramped set-point in force (altitude m, pitch rad, roll rad), or None
    """

    now_us: int
    sensor_age_s: dict
    sensor_why: dict
    drive_heartbeat_us: tuple
    drive_error_seen: tuple
    tensions: tuple
    line_slip_m: tuple
    wind_raw: float | None
    alt_innov: float
    att_innov: float
    gcs_lost: bool
    setpoint: tuple | None

    @classmethod
    def of(cls, **fields):
        """The same snapshot as the constructor's (every field by name), made without its
        frozen-field checks (the failsafe task makes one 20 times a second)."""
        if fields.keys() != _FAILSAFE_INPUT_FIELDS:
            return cls(**fields)  # the constructor's error
        inputs = object.__new__(cls)
        inputs.__dict__.update(fields)
        return inputs


_FAILSAFE_INPUT_FIELDS = FailsafeInputs.__annotations__.keys()


@dataclass(frozen=True)
class DriveTrackInputs:
    """What the drive-tracking monitor reads every control tick (before the new commands).

    Attributes
    ----------
    now_us : the tick's time, us
    armed : the vehicle is armed
    drive_state : per winch, the drive's axis state (8: closed-loop control)
    encoder_age_s : per winch, seconds since its encoder's last frame
    line_speed : per winch, the measured line speed, m/s
    line_speed_sent : per winch, the line speed the last commands asked for, m/s
    """

    now_us: int
    armed: bool
    drive_state: tuple
    encoder_age_s: tuple
    line_speed: tuple
    line_speed_sent: tuple


@dataclass
class FailsafeActions:
    """What the flight controller applies after a failsafe step, in this order.

    Attributes
    ----------
    events : (text, severity) for the event log and STATUSTEXT, in order
    target : a new operator target (after a descent: stay where the vehicle is), or None
    derived : the actions in force were derived again; the fields below hold then
    att_fallback, alt_fallback, gnss_fallback : the estimator's sensor fallbacks
    failsafe : the most severe active rule's name (HEARTBEAT CRITICAL), or None
    resume : restart the PI after a lock or relief ends: None no, True from the measured
        outputs (after a lock), False the PI only (after a relief)
    """

    events: list = field(default_factory=list)
    target: tuple | None = None
    derived: bool = False
    att_fallback: bool = False
    alt_fallback: bool = False
    gnss_fallback: bool = False
    failsafe: str | None = None
    resume: bool | None = None


@dataclass
class Rule:
    """One failsafe: ``condition(now_us) -> str | None`` (the detail when it holds)."""

    name: str
    action: str
    persist_s: object  # float, or a parameter name
    condition: object
    winch: int | None = None  # the drive or tether concerned, 0-based
    consequence_of_bus: bool = True  # not evaluated while the bus is silent
    blind_while_held: bool = False  # its condition cannot be seen while its action holds
    retrips: int = 0  # detections in a row, each within RETRIP_WINDOW_S of the last clear
    cleared_us: int | None = None
    since_us: int | None = None
    clear_since_us: int | None = None
    active: bool = False
    detected_us: int | None = None
    detail: str = ""
    history: list = field(default_factory=list)  # [(detected s, recovered s or None, detail)]


class FailsafeManager:
    """The flight controller's failsafe rules and their state (module docstring).

    Parameters
    ----------
    params : mapping
        The parameters (``FS_*``, ``WNCH_TAU``), read when the rules run.
    rate : float
        The control loop's rate, Hz (frames expected a second per sensor).
    """

    def __init__(self, params, rate: float):
        self.p = p = params
        self.rate = rate
        self.inputs: FailsafeInputs | None = None  # the snapshot of the step running
        self.failsafe: str | None = None  # the most severe active rule, as last derived
        self._actions: FailsafeActions | None = None
        self.last_vehicle_us: int | None = None  # last decoded vehicle frame
        self.window_start_us: int | None = None
        self.window_ids: dict[str, int] = {}
        self.window_junk = 0
        self.bus_ratio = 1.0
        self.bus_dup = 1.0
        self.junk_rate = 0.0
        self.track = [0.0, 0.0, 0.0]  # m: leaky integral of modelled - measured line speed
        self._track_key = None  # track_drives' constants: (leak, lag, FS_DRV_TMO) of the key
        self._track_consts = ()
        self.v_model = [0.0, 0.0, 0.0]  # m/s: the drive model's line speed
        self.error_since_us: list[int | None] = [None, None, None]
        self.lc_last_us: list[int | None] = [None, None, None]
        self.wind_last_us: int | None = None
        self.wind_lp: float | None = None
        self.alt_innov_lp = 0.0
        self.att_innov_lp = 0.0
        self.hold_target = None  # set-point held by hold / descend
        self.idle_winches: set[int] = set()
        self.relieve: dict[int, float] = {}
        self.lock = False
        self.descend = False
        self.detections = 0
        self.last_us: int | None = None
        self.rules = self._rules()
        self._by_name = {r.name: r for r in self.rules}
        self._relieve_rules = [r for r in self.rules if r.action == "relieve"]
        self.enabled = bool(p["FS_ENABLE"])
        self.wall_lost = False  # "CAN bus silent" raised on wall time (lockstep)
        # a step with every rule at rest first tried as one quiet test (:meth:`_quiet`;
        # False: the rules' loop always, its reference)
        self.quiet_steps = True
        # every rule inactive with no condition holding (since_us None), as the last step
        # left them: only then does a quiet step change nothing in the rules
        self._at_rest = False

    # ---------------------------------------------------------------- frame hooks
    def on_vehicle_frame(self, name: str, t_us: int) -> None:
        self.last_vehicle_us = t_us
        if name in FAST_FRAMES:
            self.window_ids[name] = self.window_ids.get(name, 0) + 1
        elif name == "Anemometer":
            self.wind_last_us = t_us
        if name.startswith("LoadCell"):
            self.lc_last_us[int(name[8]) - 1] = t_us

    def vehicle_frame_hook_source(self, name: str, fs: str) -> list[str]:
        """:meth:`on_vehicle_frame`'s statements for frames of ``name``, over the frame's
        time ``t`` and this manager by the name ``fs``: the generated frame paths run them
        in line (13 frames a period, one call each saved). ``window_ids`` is read each time:
        the windows replace it."""
        lines = [f"{fs}.last_vehicle_us = t"]
        if name in FAST_FRAMES:
            count = f"window[{name!r}] = window.get({name!r}, 0) + 1"
            lines += [f"window = {fs}.window_ids", count]
        elif name == "Anemometer":
            lines.append(f"{fs}.wind_last_us = t")
        if name.startswith("LoadCell"):
            lines.append(f"{fs}.lc_last_us[{int(name[8]) - 1}] = t")
        return lines

    def on_junk_frame(self) -> None:
        self.window_junk += 1

    def on_heartbeat(self, winch: int, error: int, t_us: int) -> None:
        if error and self.error_since_us[winch] is None:
            self.error_since_us[winch] = t_us
        elif not error:
            self.error_since_us[winch] = None

    # ---------------------------------------------------------------- rules
    def _rules(self) -> list[Rule]:
        R = Rule
        rules = [
            R("CAN bus silent", "lock", 0.0, self._bus_silent, consequence_of_bus=False),
        ]
        for i in range(3):
            rules += [
                R(f"winch {i + 1} silent", "lock", 0.0, self._drive_silent(i), winch=i),
                R(f"winch {i + 1} error", "lock", "FS_DRV_TMO", self._drive_error(i), winch=i),
                R(
                    f"winch {i + 1} tracking",
                    "lock",
                    0.0,
                    self._drive_tracking(i),
                    winch=i,
                    blind_while_held=True,
                ),
            ]
        rules += [
            R("IMU lost", "lock", 0.0, self._imu_lost),
            R("attitude inconsistent", "fallback", 0.0, self._att_inconsistent),
            R("altimeter lost", "fallback", 0.0, self._alt_lost),
            R("altitude inconsistent", "fallback", 0.0, self._alt_inconsistent),
            R("GNSS lost", "fallback", 0.0, self._gnss_lost),
        ]
        for i in range(3):
            rules += [
                R(f"tether {i + 1} slack", "relieve", "FS_TENS_S", self._slack(i), winch=i),
                R(f"tether {i + 1} overload", "relieve", "FS_TENS_S", self._overload(i), winch=i),
                R(f"load cell {i + 1} lost", "hold", 0.0, self._lc_lost(i), winch=i),
                R(f"tether {i + 1} slip", "warn", 0.0, self._slip(i), winch=i),
            ]
        rules += [
            # FS_WIND_S: a gust of a 25 m/s mean takes the 5 s mean over FS_WIND_MAX for a
            # few seconds, a storm for as long as it lasts (default 0: at once).
            R(
                "wind beyond envelope",
                "descend",
                "FS_WIND_S",
                self._wind_high,
                consequence_of_bus=False,
            ),
            R("anemometer lost", "warn", 0.0, self._anemometer_lost),
            R("CAN bus degraded", "hold", 0.0, self._bus_degraded),
            R("CAN duplicates", "warn", 0.0, self._bus_duplicates),
            R("CAN junk", "warn", 0.0, self._bus_junk),
            R("ground link lost", "hold", 0.0, self._gcs_lost, consequence_of_bus=False),
        ]
        return rules

    def _age_s(self, last_us, now_us) -> float:
        return math.inf if last_us is None else (now_us - last_us) * 1e-6

    def _sensor(self, sources, now_us) -> str | None:
        """Why a sensor is failed (silent, frozen or out-of-range values), or None."""
        inp = self.inputs
        tmo = self.p["FS_SENS_TMO"]
        for s in sources:
            age = inp.sensor_age_s[s]
            if age == math.inf:
                continue  # never heard: start-up (the estimator is not ready, arming refused)
            if age > tmo:
                why = inp.sensor_why.get(s, "silent")
                return f"{s} {why} for {age:.2f} s"
        return None

    def _bus_silent(self, now_us):
        if self.last_vehicle_us is None:
            return None  # nothing heard yet: start-up, not a fault
        age = self._age_s(self.last_vehicle_us, now_us)
        return f"no vehicle frame for {age:.2f} s" if age > self.p["FS_BUS_TMO"] else None

    def _drive_silent(self, i):
        def cond(now_us):
            last = self.inputs.drive_heartbeat_us[i]
            if last is None:
                return None
            age = self._age_s(last, now_us)
            return f"no heartbeat for {age:.2f} s" if age > self.p["FS_DRV_TMO"] else None

        return cond

    def _drive_error(self, i):
        def cond(now_us):
            t0 = self.error_since_us[i]
            return None if t0 is None else f"axis error 0x{self.inputs.drive_error_seen[i]:x}"

        return cond

    def _drive_tracking(self, i):
        def cond(now_us):
            e = self.track[i]
            if abs(e) > self.p["FS_DRV_TRK"]:
                return f"line {e:+.2f} m off its commands"
            return None

        return cond

    def _imu_lost(self, now_us):
        return self._sensor(("imu_att", "imu_rate"), now_us)

    def _att_inconsistent(self, now_us):
        lim = math.radians(self.p["FS_ATT_INNOV"])
        if self.att_innov_lp > lim:
            return f"AHRS {math.degrees(self.att_innov_lp):.1f} deg from the gyros' attitude"
        return None

    def _alt_lost(self, now_us):
        return self._sensor(("alt",), now_us)

    def _alt_inconsistent(self, now_us):
        if self.alt_innov_lp > self.p["FS_ALT_INNOV"]:
            return f"altimeter {self.alt_innov_lp:.1f} m from the integrated vertical speed"
        return None

    def _gnss_lost(self, now_us):
        return self._sensor(("gnss_pos", "gnss_vel"), now_us)

    def _tension(self, i, now_us):
        if self._age_s(self.lc_last_us[i], now_us) > self.p["FS_SENS_TMO"]:
            return None
        return float(self.inputs.tensions[i])

    def _slack(self, i):
        def cond(now_us):
            t = self._tension(i, now_us)
            lo = self.p["FS_TENS_MIN"]
            return f"tension {t:.0f} N < {lo:g} N" if t is not None and t < lo else None

        return cond

    def _overload(self, i):
        def cond(now_us):
            t = self._tension(i, now_us)
            hi = self.p["FS_TENS_MAX"]
            return f"tension {t:.0f} N > {hi:g} N" if t is not None and t > hi else None

        return cond

    def _slip(self, i):
        def cond(now_us):
            jump = self.inputs.line_slip_m[i]
            if abs(jump) > self.p["FS_SLIP_M"]:
                way = "paid out" if jump > 0 else "drawn in"
                return f"line {abs(jump):.2f} m {way} beyond its encoder (slipped on the drum)"
            return None

        return cond

    def _lc_lost(self, i):
        def cond(now_us):
            if self.lc_last_us[i] is None and self.last_vehicle_us is None:
                return None
            age = self._age_s(self.lc_last_us[i], now_us)
            return f"no tension for {age:.2f} s" if age > self.p["FS_SENS_TMO"] else None

        return cond

    def _wind_high(self, now_us):
        w, p = self.wind_lp, self.p
        if w is None:
            return None
        rule = self._by_name["wind beyond envelope"]
        limit = p["FS_WIND_MAX"] - (p["FS_WIND_HYS"] if rule.active else 0.0)
        return f"mean wind {w:.1f} m/s > {limit:g} m/s" if w > limit else None

    def _anemometer_lost(self, now_us):
        if self.wind_last_us is None:
            return None
        age = self._age_s(self.wind_last_us, now_us)
        return f"no wind reading for {age:.1f} s" if age > ANEMOMETER_TMO_S else None

    def _bus_degraded(self, now_us):
        r = self.bus_ratio
        lim = self.p["FS_BUS_MIN"]
        return f"{100 * r:.0f} % of the expected frames" if r < lim else None

    def _bus_duplicates(self, now_us):
        return f"frames {self.bus_dup:.1f} times each" if self.bus_dup > 1.5 else None

    def _bus_junk(self, now_us):
        lim = self.p["FS_BUS_JUNK"]
        return f"{self.junk_rate:.0f} unknown or bad frames/s" if self.junk_rate > lim else None

    def _gcs_lost(self, now_us):
        return "no ground station heartbeat" if self.inputs.gcs_lost else None

    # ---------------------------------------------------------------- the task
    def step(self, inputs: FailsafeInputs) -> FailsafeActions:
        """One failsafe tick: evaluate every rule on ``inputs``; the actions to apply."""
        self.inputs, self._actions = inputs, FailsafeActions()
        now_us, p = inputs.now_us, self.p
        dt = PERIOD_US * 1e-6 if self.last_us is None else (now_us - self.last_us) * 1e-6
        self.last_us = now_us
        self._measure(now_us, dt)
        if self.quiet_steps and self._at_rest and self._quiet(now_us):
            return self._actions  # the loop below would only set since_us None again
        silent = self._by_name["CAN bus silent"]
        changed = False
        for r in self.rules:
            if silent.active and r.consequence_of_bus:
                r.since_us = None  # consequences of the silence are not separate faults
                continue
            detail = r.condition(now_us)
            if detail is not None:
                r.clear_since_us = None
                if r.since_us is None:
                    r.since_us = now_us
                persist = p[r.persist_s] if isinstance(r.persist_s, str) else r.persist_s
                if not r.active and (now_us - r.since_us) * 1e-6 >= persist:
                    r.active, r.detected_us, r.detail = True, now_us, detail
                    if r.blind_while_held:
                        again = r.cleared_us is not None and (
                            (now_us - r.cleared_us) * 1e-6 <= RETRIP_WINDOW_S
                        )
                        r.retrips = min(r.retrips + 1, RETRIP_MAX_DOUBLINGS) if again else 0
                    r.history.append([now_us * 1e-6, None, detail])
                    self.detections += 1
                    changed = True
                    self._on_detect(r)
            else:
                r.since_us = None
                if r.active:
                    if r.clear_since_us is None:
                        r.clear_since_us = now_us
                    if (now_us - r.clear_since_us) * 1e-6 >= p["FS_RECOV_S"] * 2**r.retrips:
                        r.active, r.cleared_us = False, now_us
                        r.history[-1][1] = now_us * 1e-6
                        changed = True
                        self._event(
                            f"failsafe cleared: {r.name} after "
                            f"{(now_us - r.detected_us) * 1e-6:.1f} s",
                            "notice",
                        )
        if changed or any(r.active for r in self._relieve_rules):
            self._apply()
        self._at_rest = not any(r.active or r.since_us is not None for r in self.rules)
        return self._actions

    def _quiet(self, now_us: int) -> bool:
        """Whether no rule's condition holds at ``now_us`` (on :attr:`inputs`): every
        condition of :meth:`_rules` returning None, written out as one test, in the same
        comparisons (a NaN compares false in both), with the parameters read once. The
        conditions only read, so with every rule at rest a quiet step is the loop's
        (``tests/firmware/test_failsafe_quiet_step_matches_the_rules.py``)."""
        inp, p = self.inputs, self.p
        inf = math.inf
        last = self.last_vehicle_us
        if last is not None and (now_us - last) * 1e-6 > p["FS_BUS_TMO"]:
            return False  # CAN bus silent
        drv_tmo, trk = p["FS_DRV_TMO"], p["FS_DRV_TRK"]
        for i in range(3):
            beat = inp.drive_heartbeat_us[i]
            if beat is not None and (now_us - beat) * 1e-6 > drv_tmo:
                return False  # winch silent
            if self.error_since_us[i] is not None or abs(self.track[i]) > trk:
                return False  # winch error, winch tracking
        ages, tmo = inp.sensor_age_s, p["FS_SENS_TMO"]
        for s in ("imu_att", "imu_rate", "alt", "gnss_pos", "gnss_vel"):
            age = ages[s]
            if age != inf and age > tmo:
                return False  # IMU, altimeter or GNSS lost
        if (
            self.att_innov_lp > math.radians(p["FS_ATT_INNOV"])
            or self.alt_innov_lp > p["FS_ALT_INNOV"]
        ):
            return False  # attitude or altitude inconsistent
        lo, hi, slip = p["FS_TENS_MIN"], p["FS_TENS_MAX"], p["FS_SLIP_M"]
        for i in range(3):
            seen = self.lc_last_us[i]
            age = inf if seen is None else (now_us - seen) * 1e-6
            if not age > tmo:  # a tension read (_tension): slack or overload
                t = float(inp.tensions[i])
                if t < lo or t > hi:
                    return False
            if (seen is not None or last is not None) and age > tmo:
                return False  # load cell lost
            if abs(inp.line_slip_m[i]) > slip:
                return False  # tether slip
        w = self.wind_lp
        if w is not None:
            wind_rule = self._by_name["wind beyond envelope"]
            limit = p["FS_WIND_MAX"] - (p["FS_WIND_HYS"] if wind_rule.active else 0.0)
            if w > limit:
                return False  # wind beyond envelope
        heard = self.wind_last_us
        if heard is not None and (now_us - heard) * 1e-6 > ANEMOMETER_TMO_S:
            return False  # anemometer lost
        return not (
            self.bus_ratio < p["FS_BUS_MIN"] or self.bus_dup > 1.5
            or self.junk_rate > p["FS_BUS_JUNK"] or inp.gcs_lost
        )  # fmt: skip

    def _event(self, text: str, severity: str) -> None:
        self._actions.events.append((text, severity))

    def _measure(self, now_us: int, dt: float) -> None:
        """Windows, filters and integrals the rules read."""
        if self.window_start_us is None:
            if self.last_vehicle_us is None:
                return self._measure_filters(dt)  # windows start with the first frame
            self.window_start_us = now_us
            self.window_ids, self.window_junk = {}, 0
        span = (now_us - self.window_start_us) * 1e-6
        if span >= 1.0:
            # Of the frames that came at all: a sensor that stopped is that sensor's fault
            # (its own rule), frames lost here and there are the bus's.
            per_frame = span * self.rate
            seen = sorted(min(n, per_frame) for n in self.window_ids.values())
            self.bus_ratio = seen[len(seen) // 2] / per_frame if seen else 1.0
            per_id = [n / (span * self.rate) for n in self.window_ids.values()]
            self.bus_dup = sorted(per_id)[len(per_id) // 2] if per_id else 1.0
            self.junk_rate = self.window_junk / span
            self.window_start_us, self.window_junk = now_us, 0
            self.window_ids = {}
        self._measure_filters(dt)

    def _measure_filters(self, dt: float) -> None:
        inp = self.inputs
        w = inp.wind_raw
        if w is not None:
            a = min(1.0, dt / self.p["FS_WIND_TC"])
            self.wind_lp = w if self.wind_lp is None else self.wind_lp + a * (w - self.wind_lp)
        a = min(1.0, dt / self.p["FS_INNOV_S"])
        self.alt_innov_lp += a * (abs(inp.alt_innov) - self.alt_innov_lp)
        self.att_innov_lp += a * (abs(inp.att_innov) - self.att_innov_lp)

    def track_drives(self, inputs: DriveTrackInputs, dt: float) -> None:
        """Every control tick, before the new commands: the drive model (the first-order
        lag WNCH_TAU of the line speed behind its command) follows the commands sent, and
        the leaky integral of model minus measured speed is the line's tracking error."""
        self.track_lines(inputs.armed, inputs.drive_state, inputs.encoder_age_s,
                         inputs.line_speed, inputs.line_speed_sent, dt)  # fmt: skip

    def track_lines(self, armed, drive_state, ages, speeds, sent, dt: float) -> None:
        """:meth:`track_drives` of the snapshot's fields (``armed``, ``drive_state``,
        ``encoder_age_s``, ``line_speed``, ``line_speed_sent``) without the snapshot: the
        flight controller's path every control tick."""
        p = self.p
        version = getattr(p, "version", None)
        key = (version, dt)
        if version is None or key != self._track_key:  # again when a parameter has changed
            self._track_consts = (
                math.exp(-dt / TRACK_LEAK_S), 1.0 - math.exp(-dt / p["WNCH_TAU"]), p["FS_DRV_TMO"]
            )  # fmt: skip
            self._track_key = key
        leak, lag, tmo = self._track_consts
        track, v_model, idle = self.track, self.v_model, self.idle_winches
        armed_unlocked = armed and not self.lock
        for i, state in enumerate(drive_state):
            measured = speeds[i]
            live = armed_unlocked and state == AXIS_STATE_CLOSED_LOOP_CONTROL and i not in idle
            if live and ages[i] <= tmo:
                track[i] = track[i] * leak + (v_model[i] - measured) * dt
            else:
                track[i] = 0.0
            # the command sent last tick is the one the drive follows now
            v_model[i] += lag * (sent[i] - v_model[i])
            if not live:
                v_model[i] = measured

    def _on_detect(self, r: Rule) -> None:
        severity = "warning" if r.action in ("warn", "fallback") else "critical"
        act = r.action if self.enabled else f"{r.action} (FS_ENABLE 0: no action)"
        self._event(f"failsafe: {r.name}: {r.detail}; action {act}", severity)

    def bus_lost_wall(self, inputs: FailsafeInputs, silent_s: float) -> FailsafeActions:
        """Lockstep: no frame for ``silent_s`` s of wall time (> FS_BUS_TMO). Simulated time
        stands still without the plant's sync frames, so the rule above cannot see it:
        the plant process (or the bus) is gone. "CAN bus silent" is raised now (STATUSTEXT,
        HEARTBEAT CRITICAL, lock)."""
        self.inputs, self._actions = inputs, FailsafeActions()
        r = self._by_name["CAN bus silent"]
        if r.active:
            return self._actions
        now_us = inputs.now_us
        r.active, r.detected_us = True, now_us
        r.detail = f"no frame for {silent_s:.2f} s of wall time (lockstep: the plant stopped)"
        r.history.append([now_us * 1e-6, None, r.detail])
        self.detections += 1
        self.wall_lost = True
        self._at_rest = False
        self._on_detect(r)
        self._apply()
        return self._actions

    def bus_back_wall(self, inputs: FailsafeInputs, silent_s: float) -> FailsafeActions:
        """Lockstep: frames again after :meth:`bus_lost_wall` (a plant that was only slow).
        The rule clears before the next tick, with no bumpless restart: no control step ran
        while it was raised, so the trajectory is the one without the pause."""
        self.inputs, self._actions = inputs, FailsafeActions()
        r = self._by_name["CAN bus silent"]
        if not self.wall_lost:
            return self._actions
        self.wall_lost = False
        self._at_rest = False  # the next step's loop finds out
        r.active, r.since_us, r.clear_since_us = False, None, None
        r.history[-1][1] = inputs.now_us * 1e-6
        self._event(f"failsafe cleared: CAN bus silent: frames again after {silent_s:.2f} s "
                    "of wall time", "notice")  # fmt: skip
        self._apply(resume=False)
        return self._actions

    def _apply(self, resume: bool = True) -> None:
        """Derive the actions in force from the active rules (``resume`` False: no
        bumpless restart when a lock ends)."""
        out, setpoint = self._actions, self.inputs.setpoint
        active = [r for r in self.rules if r.active]
        was_locked, was_relieving = self.lock, bool(self.relieve)
        if not self.enabled:
            active_actions = []
        else:
            active_actions = active
        self.lock = any(r.action == "lock" for r in active_actions)
        self.idle_winches = {
            r.winch for r in active_actions if r.action == "lock" and r.winch is not None
        }
        self.relieve = {}
        for r in active_actions:
            # Relief only while the tension is out of band: a line taut again is not reeled
            # further while the rule waits out FS_RECOV_S.
            if r.action == "relieve" and not self.lock and r.clear_since_us is None:
                sign = -1.0 if "slack" in r.name else 1.0  # reel in a slack line
                self.relieve[r.winch] = sign * self.p["FS_TENS_SPD"]
        descended = self.descend
        self.descend = any(r.action == "descend" for r in active_actions)
        if descended and not self.descend and setpoint is not None:
            # After a descent the vehicle stays where it is: climbing back into a wind that
            # has just dropped is the operator's decision, not the firmware's.
            out.target = tuple(setpoint)
            self._event("failsafe: staying at the safe altitude; climb on command", "notice")
        holding = any(r.action in ("hold", "descend") for r in active_actions)
        if holding and self.hold_target is None and setpoint is not None:
            self.hold_target = tuple(setpoint)
        elif not holding:
            self.hold_target = None
        names = {r.name for r in active}
        out.derived = True
        out.att_fallback = self.enabled and "attitude inconsistent" in names
        out.alt_fallback = self.enabled and bool(
            names & {"altimeter lost", "altitude inconsistent"}
        )
        out.gnss_fallback = self.enabled and "GNSS lost" in names
        serious = [r for r in active if r.action not in ("warn", "fallback")]
        top = max(serious, key=lambda r: ACTION_RANK[r.action], default=None)
        self.failsafe = out.failsafe = top.name if top is not None else None
        if resume and (was_locked or was_relieving) and not (self.lock or self.relieve):
            # After a lock (seconds with the winches held) the ramp restarts from where the
            # vehicle is; after a relief (a line moved while the others held) only the PI
            # restarts: restarting the ramp there would ratchet the set-point down with
            # every relief.
            out.resume = was_locked

    def target(self, target):
        """The target the controller follows: the operator's, unless a rule holds one."""
        if not self.enabled or self.hold_target is None:
            return target
        alt, pitch, roll = self.hold_target
        if self.descend:
            return (self.p["FS_ALT_SAFE"], pitch, 0.0)
        return (alt, pitch, roll)

    def status(self) -> dict:
        return {
            "active": [r.name for r in self.rules if r.active],
            "failsafe": self.failsafe,
            "detections": self.detections,
            "history": {r.name: r.history for r in self.rules if r.history},
        }
