"""The MAVLink link's telemetry: the streams at their intervals, HEARTBEAT of the vehicle
and of the winches, STATUSTEXT of the flight controller's events (and the link's own,
within EVENTS_PER_S), and the ground-link watchdog.

A mixin of :class:`~firmware.mavlink.link.MavlinkLink`; it reads the flight controller's
estimate, set-points, commands and counters and changes nothing but the link-loss mode
fallback (MANUAL -> HOLD).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from ..can.database import AXIS_STATE_CLOSED_LOOP_CONTROL
from ..state_layout import LU0, PHI, PSI, S0, THETA, VEL_BODY, XN, YE, ZD, P, Q, R
from .contract import HOLD, MANUAL, NVF_NAMES, RECOVER, STANDBY, TRACK

GRAVITY = 9.80665  # m/s^2: WINCH_STATUS tension is in kg
SEVERITY = {
    "emergency": mavlink.MAV_SEVERITY_EMERGENCY,
    "alert": mavlink.MAV_SEVERITY_ALERT,
    "critical": mavlink.MAV_SEVERITY_CRITICAL,
    "error": mavlink.MAV_SEVERITY_ERROR,
    "warning": mavlink.MAV_SEVERITY_WARNING,
    "notice": mavlink.MAV_SEVERITY_NOTICE,
    "info": mavlink.MAV_SEVERITY_INFO,
    "debug": mavlink.MAV_SEVERITY_DEBUG,
}
EVENTS_PER_S = 20  # refusals recorded in the event log per second; beyond: STATUSTEXT only
UINT16_MAX = 65535
INT16_MAX = 32767
# Telemetry streams: message id -> default interval (us; 0 = only on request).
# HEARTBEAT is not among them: it is sent at 1 Hz by its own task, whatever is asked.
DEFAULT_INTERVALS_US = {
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1_000_000,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1_000_000,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 100_000,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 200_000,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 200_000,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 500_000,
    mavlink.MAVLINK_MSG_ID_WINCH_STATUS: 500_000,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 500_000,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 5_000_000,
}
# Messages sent on request only (MAV_CMD_REQUEST_MESSAGE) besides the streams.
ON_REQUEST = (
    mavlink.MAVLINK_MSG_ID_HEARTBEAT,
    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
)


def _clip16(v: int) -> int:
    return int(max(0, min(UINT16_MAX, v)))


@dataclass
class _Stream:
    msg_id: int
    interval_us: int
    next_due_us: int | None = None
    # the first send's delay after the link starts (one tick more for each stream: the
    # streams' sends then fall in different ticks, see MavlinkLink's streams)
    phase_us: int = 0


class Telemetry:
    """Streams, heartbeats, STATUSTEXT and the ground-link watchdog of the link."""

    def _tx_task(self, now_us: int) -> None:
        for s in self.streams.values():
            if s.interval_us <= 0:
                continue
            if s.next_due_us is None:
                s.next_due_us, s.phase_us = now_us + s.phase_us, 0
            if now_us >= s.next_due_us:
                self._send_message(s.msg_id)
                s.next_due_us += s.interval_us
                if s.next_due_us <= now_us:  # missed slots are skipped, not bunched
                    s.next_due_us = now_us + s.interval_us
        self._send_params(self.params_per_tick)
        if not self.cut:  # events wait for the link to come back
            self._drain_events()

    def _drain_events(self, limit: int = 16) -> None:
        events = self.fc.counters.events
        while self.events_sent < len(events) and limit > 0:
            _, severity, text = events[self.events_sent]
            self.events_sent += 1
            limit -= 1
            self._statustext(SEVERITY.get(severity, mavlink.MAV_SEVERITY_INFO), str(text))

    def _note(self, text: str, severity: str = "info") -> None:
        """An event of the link's own (a refusal and its reason): recorded in the flight
        controller's event log while the budget lasts (EVENTS_PER_S a second), otherwise
        only sent as STATUSTEXT, so a flood of refused commands cannot grow the log."""
        if self.event_tokens > 0:
            self.event_tokens -= 1
            self.fc.event(text, severity)
        else:
            self.counters.events_not_logged += 1
            self._statustext(SEVERITY.get(severity, mavlink.MAV_SEVERITY_INFO), text)

    def _statustext(self, severity: int, text: str) -> None:
        data = text.encode("utf-8", errors="replace")
        if len(data) <= 50:
            self.mav.statustext_send(severity, data)
            return
        # Longer texts: chunks of 50 bytes with a common id (MAVLink 2 STATUSTEXT).
        self.statustext_id = self.statustext_id % 65535 + 1
        chunks = [data[i : i + 50] for i in range(0, len(data), 50)][:255]
        for seq, chunk in enumerate(chunks):
            self.mav.statustext_send(severity, chunk, self.statustext_id, seq)
        if len(data) % 50 == 0:
            self.mav.statustext_send(severity, b"", self.statustext_id, len(chunks))

    def _hb_task(self, now_us: int) -> None:
        self.event_tokens = EVENTS_PER_S
        self._expire_peers()
        self._send_heartbeats()
        self._watch_gcs(now_us)

    def _watch_gcs(self, now_us: int) -> None:
        fc = self.fc
        if self.gcs_last_us is None or self.gcs_lost:
            return
        timeout_us = fc.p["FS_GCS_TMO"] * 1e6
        if now_us - self.gcs_last_us > timeout_us:
            self.gcs_lost = True
            self.counters.gcs_link_losses += 1
            who = (
                "any ground station"
                if int(fc.p["GCS_ALLOW"]) == 0
                else f"system {int(fc.p['GCS_SYSID'])} (GCS_SYSID)"
            )
            fc.event(
                f"GCS link lost: no message from {who} for "
                f"{(now_us - self.gcs_last_us) * 1e-6:.1f} s",
                "critical",
            )
            if fc.armed and fc.mode == MANUAL:  # stop following the operator's rates
                fc.manual_rate[:] = 0.0
                fc.set_mode(HOLD)

    def _heartbeat_fields(self) -> tuple[int, int]:
        fc = self.fc
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if fc.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            if fc.mode == MANUAL:
                base |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            elif fc.mode in (HOLD, TRACK):
                base |= (
                    mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
                )
            elif fc.mode == RECOVER:
                base |= mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        if self.gcs_lost and fc.armed or getattr(fc, "failsafe", None):
            state = mavlink.MAV_STATE_CRITICAL
        elif fc.armed:
            state = mavlink.MAV_STATE_ACTIVE
        else:
            state = mavlink.MAV_STATE_STANDBY
        return base, state

    def _send_heartbeats(self) -> None:
        base, state = self._heartbeat_fields()
        self.mav.heartbeat_send(
            mavlink.MAV_TYPE_AIRSHIP, mavlink.MAV_AUTOPILOT_GENERIC, base, int(self.fc.mode), state
        )
        for i, wm in enumerate(self.winch_mav):
            d = self.fc.drives[i]
            ok = d.last_heartbeat_us is not None and not d.error
            wm.heartbeat_send(
                mavlink.MAV_TYPE_WINCH,
                mavlink.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mavlink.MAV_STATE_ACTIVE if ok else mavlink.MAV_STATE_UNINIT,
            )

    def _send_message(self, mid: int) -> None:
        fn = self._SENDERS.get(mid)
        if fn is not None:
            fn(self)

    def _send_sys_status(self) -> None:
        fc = self.fc
        st = fc.scheduler.stats
        el = fc.scheduler.elapsed_us
        e0, b0 = self.load_window
        if el - e0 > 0:
            self.last_load = (st.busy_us - b0) / (el - e0)
            self.load_window = (el, st.busy_us)
        ok, bad = self.rx_ok_window
        if ok + bad:
            self.drop_rate = bad / (ok + bad)
            self.rx_ok_window = [0, 0]
        S = mavlink
        bits = {
            "imu_att": S.MAV_SYS_STATUS_SENSOR_3D_ACCEL | S.MAV_SYS_STATUS_AHRS,
            "imu_rate": S.MAV_SYS_STATUS_SENSOR_3D_GYRO,
            "alt": S.MAV_SYS_STATUS_SENSOR_GPS,
            "gnss_pos": S.MAV_SYS_STATUS_SENSOR_GPS,
            "gnss_vel": S.MAV_SYS_STATUS_SENSOR_GPS,
            "enc1": S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,
            "enc2": S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,
            "enc3": S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,
        }
        stale = fc.p["EST_STALE_MS"] * 1e-3
        present = 0
        unhealthy = 0
        for source, age in fc.est.health(fc.now_us).items():
            b = bits.get(source, 0)
            present |= b
            if not age <= stale:
                unhealthy |= b
        control = (
            S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        )
        present |= control
        enabled = present if fc.armed and fc.mode != STANDBY else present & ~control
        self._signing_counts()
        c = self.counters
        self.mav.sys_status_send(
            present,
            enabled,
            present & ~unhealthy,
            int(min(1000, max(0.0, self.last_load) * 1000)),  # d%: 0.1 % units
            UINT16_MAX,
            -1,
            -1,
            int(min(10000, self.drop_rate * 10000)),  # c%
            _clip16(c.bad_packets + c.bad_datagrams + c.truncated),
            _clip16(c.signing_rejected),
            _clip16(c.param_refused),
            _clip16(c.dropped_over_bound),
            _clip16(c.handler_errors),
        )

    def _send_system_time(self) -> None:
        self.mav.system_time_send(0, self._time_boot_ms())

    def _send_attitude(self) -> None:
        x = self.fc.x_est
        self.mav.attitude_send(
            self._time_boot_ms(), x[PHI], x[THETA], x[PSI], x[P], x[Q], x[R]
        )  # fmt: skip

    def _ned_velocity(self) -> np.ndarray:
        x = self.fc.x_est
        phi, th, psi = x[PHI], x[THETA], x[PSI]
        cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(th), math.sin(th),
                                  math.cos(psi), math.sin(psi))  # fmt: skip
        r = np.array(
            [
                [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
                [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
                [-st, sf * ct, cf * ct],
            ]
        )
        return r @ x[VEL_BODY]

    def _send_local_position(self) -> None:
        x = self.fc.x_est
        v = self._ned_velocity()
        self.mav.local_position_ned_send(
            self._time_boot_ms(), x[XN], x[YE], x[ZD], v[0], v[1], v[2]
        )  # fmt: skip

    def _global(self) -> tuple[int, int, int, int]:
        x = self.fc.x_est
        lat0, lon0, alt0 = self.home
        r_earth = 6378137.0
        lat = lat0 + math.degrees(x[XN] / r_earth)
        lon = lon0 + math.degrees(x[YE] / (r_earth * max(1e-6, math.cos(math.radians(lat0)))))
        return (
            int(round(lat * 1e7)),
            int(round(lon * 1e7)),
            int(round((alt0 - x[ZD]) * 1000)),
            int(round(-x[ZD] * 1000)),
        )

    def _send_global_position(self) -> None:
        x = self.fc.x_est
        lat, lon, alt, rel = self._global()
        v = self._ned_velocity()
        hdg = int(round(math.degrees(x[PSI]) % 360 * 100)) % 36000
        self.mav.global_position_int_send(
            self._time_boot_ms(), lat, lon, alt, rel, *(int(round(c * 100)) for c in v), hdg
        )  # fmt: skip

    def _send_vfr_hud(self) -> None:
        fc = self.fc
        x = fc.x_est
        v = self._ned_velocity()
        wind = getattr(fc, "wind_raw", None)
        self.mav.vfr_hud_send(
            float(wind) if wind is not None else 0.0,  # airspeed: the anemometer's wind
            math.hypot(v[0], v[1]),
            int(round(math.degrees(x[PSI]))) % 360,
            0,
            -x[ZD],
            -v[2],
        )  # fmt: skip

    def _send_winch_status(self) -> None:
        fc = self.fc
        x = fc.x_est
        t = int(fc.now_us)
        for i, wm in enumerate(self.winch_mav):
            d = fc.drives[i]
            speed = float(x[S0 + i])
            status = 0
            if d.last_heartbeat_us is not None and not d.error:
                status |= mavlink.MAV_WINCH_STATUS_HEALTHY
            if abs(speed) > 0.01:
                status |= mavlink.MAV_WINCH_STATUS_MOVING
            if d.state == AXIS_STATE_CLOSED_LOOP_CONTROL:  # the drive holds the drum
                status |= mavlink.MAV_WINCH_STATUS_CLUTCH_ENGAGED
            tension = float(fc.tensions[i])
            wm.winch_status_send(
                t, float(x[LU0 + i]), speed, tension / GRAVITY if math.isfinite(tension) else
                math.nan, math.nan, math.nan, INT16_MAX, status,
            )  # fmt: skip

    def _send_named_values(self) -> None:
        fc = self.fc
        t = self._time_boot_ms()
        meas = fc.measured_outputs()
        sp = fc.setpoint if fc.setpoint is not None else (math.nan,) * 3
        tgt = fc.target if fc.target is not None else (math.nan,) * 3
        wind = getattr(fc, "wind_raw", None)
        values = (
            *sp,
            *tgt,
            *(float(sp[i]) - float(meas[i]) for i in range(3)),
            float(wind) if wind is not None else math.nan,
            *(float(c) for c in fc.commands),
        )
        for name, v in zip(NVF_NAMES, values, strict=True):
            self.mav.named_value_float_send(t, name.encode("ascii"), float(v))

    def _send_home(self) -> None:
        lat0, lon0, alt0 = self.home
        self.mav.home_position_send(
            int(round(lat0 * 1e7)), int(round(lon0 * 1e7)), int(round(alt0 * 1000)),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.fc.now_us),
        )  # fmt: skip

    def _send_autopilot_version(self) -> None:
        S = mavlink
        caps = (
            S.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | S.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | S.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | S.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | S.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        )
        major, minor, patch = _version()
        sw = (major << 24) | (minor << 16) | (patch << 8) | S.FIRMWARE_VERSION_TYPE_DEV
        self.mav.autopilot_version_send(
            caps, sw, 0, 0, 0, list(b"lta-hil\x00"), [0] * 8, [0] * 8, 0, 0, self.sysid,
        )  # fmt: skip

    _SENDERS = {
        mavlink.MAVLINK_MSG_ID_HEARTBEAT: lambda self: self._send_heartbeats(),
        mavlink.MAVLINK_MSG_ID_SYS_STATUS: _send_sys_status,
        mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: _send_system_time,
        mavlink.MAVLINK_MSG_ID_ATTITUDE: _send_attitude,
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _send_local_position,
        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _send_global_position,
        mavlink.MAVLINK_MSG_ID_VFR_HUD: _send_vfr_hud,
        mavlink.MAVLINK_MSG_ID_WINCH_STATUS: _send_winch_status,
        mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: _send_named_values,
        mavlink.MAVLINK_MSG_ID_HOME_POSITION: _send_home,
        mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: _send_autopilot_version,
    }


def _version() -> tuple[int, int, int]:
    try:
        from importlib.metadata import version

        parts = [int(p) for p in version("lta-hil").split(".")[:3]]
    except Exception:
        parts = [0, 1, 0]
    while len(parts) < 3:
        parts.append(0)
    return parts[0], parts[1], parts[2]
