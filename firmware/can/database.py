"""The CAN database (``lta_hil.dbc``) and the codec both sides use to build and read frames.

The DBC is the one contract between the firmware and the plant (DESIGN.md, "CAN database"):
the three winch drives (nodes 1-3) and the base's turntable drive (node 4) in the ODrive
"CAN Simple" protocol, the project's sensor frames as scaled integers at each sensor's
resolution, and the lockstep sync frame.
Every frame is encoded and decoded here, through the codecs compiled from the DBC at load
(:mod:`firmware.can.codegen`, byte for byte cantools'); nothing is packed by hand.

Examples
--------
>>> codec = CanCodec()
>>> msg = codec.encode("Winch1_Set_Input_Vel", {"Input_Vel": 2.5, "Input_Torque_FF": 0.0})
>>> hex(msg.arbitration_id), msg.is_extended_id
('0x2d', False)
>>> codec.decode(msg)
('Winch1_Set_Input_Vel', {'Input_Vel': 2.5, 'Input_Torque_FF': 0.0})
"""

from __future__ import annotations

import functools
import importlib.resources
import math
import numbers
import struct
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import can
import cantools
from cantools.database.can import Database, Message

from .codegen import CodegenError, MessageCodec, compile_database, compile_group

DBC_NAME = "lta_hil.dbc"

#: ODrive CAN Simple command ids used by this project (cmd_id, the low 5 bits of the id).
ODRIVE_CMD: dict[str, int] = {
    "Heartbeat": 0x01,
    "Set_Axis_State": 0x07,
    "Get_Encoder_Estimates": 0x09,
    "Set_Input_Vel": 0x0D,
    "Clear_Errors": 0x18,
}
#: ODrive node ids of the three winch drives (1 fore, 2 aft starboard, 3 aft port).
WINCH_NODES: tuple[int, ...] = (1, 2, 3)
#: ODrive node id of the base station's turntable drive (the DBC's ``Turntable_*`` frames).
TURNTABLE_NODE = 4
#: ODrive AxisState values the firmware uses (the full table is in the DBC's VAL_).
AXIS_STATE_IDLE = 1
AXIS_STATE_CLOSED_LOOP_CONTROL = 8


class CanDatabaseError(Exception):
    """The CAN database cannot be loaded, or a frame cannot be encoded or decoded."""


class UnknownFrame(CanDatabaseError):
    """A frame id (or message name) that the database does not define."""


class BadFrame(CanDatabaseError):
    """A frame of a known id that cannot be decoded: wrong length / DLC, error or remote frame."""


def default_dbc_path() -> Path:
    """Path of the packaged ``lta_hil.dbc`` (inside the ``firmware.can`` package)."""
    return Path(str(importlib.resources.files(__package__).joinpath(DBC_NAME)))


def load_database(path: str | Path | None = None) -> Database:
    """Load a DBC file with cantools (strict: overlapping or oversized signals are errors).

    Parameters
    ----------
    path : str or Path, optional
        The DBC file; default the packaged ``lta_hil.dbc``.

    Returns
    -------
    cantools.database.can.Database

    Raises
    ------
    CanDatabaseError
        The file is missing, unreadable or not a valid DBC; the message names the file.
    """
    if path is None:
        resource = importlib.resources.files(__package__).joinpath(DBC_NAME)
        with importlib.resources.as_file(resource) as real:
            return _load(Path(real))
    return _load(Path(path))


def _load(path: Path) -> Database:
    try:
        db = cantools.database.load_file(str(path), database_format="dbc", strict=True)
    except OSError as exc:
        raise CanDatabaseError(f"{path}: cannot read the CAN database: {exc.strerror}") from None
    except Exception as exc:  # cantools raises several types (ParseError, UnsupportedDatabase...)
        raise CanDatabaseError(f"{path}: not a valid DBC file: {exc}") from None
    if not isinstance(db, Database) or not db.messages:
        raise CanDatabaseError(f"{path}: the DBC file defines no CAN messages")
    return db


@functools.cache
def _default_database() -> Database:
    return load_database()


@functools.cache
def _default_compiled():
    """The default database compiled, once a process (its codecs are frozen: every
    :class:`CanCodec` of it shares them)."""
    return compile_database(_default_database())


def odrive_arbitration_id(node: int, cmd_id: int) -> int:
    """The 11-bit id of an ODrive CAN Simple frame: ``node_id << 5 | cmd_id``.

    Parameters
    ----------
    node : int
        ODrive node id, 0..63.
    cmd_id : int
        Command id, 0..31 (e.g. 0x0D Set_Input_Vel).

    Examples
    --------
    >>> hex(odrive_arbitration_id(1, 0x0D)), hex(odrive_arbitration_id(3, 0x01))
    ('0x2d', '0x61')
    """
    if not (isinstance(node, int) and 0 <= node <= 0x3F):
        raise ValueError(f"ODrive node id must be an integer 0..63, got {node!r}")
    if not (isinstance(cmd_id, int) and 0 <= cmd_id <= 0x1F):
        raise ValueError(f"ODrive command id must be an integer 0..31, got {cmd_id!r}")
    return node << 5 | cmd_id


def winch_message(node: int, cmd_name: str) -> str:
    """The DBC message name of ODrive command ``cmd_name`` for winch drive ``node``.

    >>> winch_message(2, "Set_Input_Vel")
    'Winch2_Set_Input_Vel'
    """
    if node not in WINCH_NODES:
        raise CanDatabaseError(f"winch node must be one of {WINCH_NODES}, got {node!r}")
    if cmd_name not in ODRIVE_CMD:
        raise CanDatabaseError(
            f"unknown ODrive command {cmd_name!r}; the DBC has {', '.join(ODRIVE_CMD)}"
        )
    return f"Winch{node}_{cmd_name}"


def turntable_message(cmd_name: str) -> str:
    """The DBC message name of ODrive command ``cmd_name`` for the turntable drive
    (node :data:`TURNTABLE_NODE`).

    >>> turntable_message("Set_Input_Vel")
    'Turntable_Set_Input_Vel'
    """
    if cmd_name not in ODRIVE_CMD:
        raise CanDatabaseError(
            f"unknown ODrive command {cmd_name!r}; the DBC has {', '.join(ODRIVE_CMD)}"
        )
    return f"Turntable_{cmd_name}"


def resolution(message: str, signal: str, db: Database | None = None) -> float:
    """The quantum of a signal: its DBC scale (physical units per count).

    Returns 0.0 for an IEEE float signal (the ODrive float32 signals): it has no fixed
    step; a value survives the bus as ``numpy.float32(value)``.

    Parameters
    ----------
    message, signal : str
        Message and signal names, e.g. ``("IMU_Attitude", "Roll")`` (0.01 deg).
    db : Database, optional
        Default the packaged database.
    """
    sig = _signal(db or _default_database(), message, signal)
    return 0.0 if sig.is_float else float(sig.scale)


def _signal(db: Database, message: str, signal: str):
    try:
        msg = db.get_message_by_name(message)
    except KeyError:
        raise UnknownFrame(f"no message {message!r} in the CAN database") from None
    try:
        return msg.get_signal_by_name(signal)
    except KeyError:
        names = ", ".join(s.name for s in msg.signals)
        raise CanDatabaseError(
            f"message {message} has no signal {signal!r} (it has {names})"
        ) from None


def line_speed_to_motor_rps(v_mps: float, drum_radius_m: float, gear_ratio: float) -> float:
    """Winch line speed to motor speed, the firmware's conversion for ``Input_Vel``.

    ``motor rev/s = v / (2 pi r) * gear_ratio``; positive = paying out, on both sides.

    Parameters
    ----------
    v_mps : float
        Line speed, m/s (positive paying out).
    drum_radius_m : float
        Drum radius r, m (> 0): the firmware's own parameter; the plant has its own copy
        in its vehicle file.
    gear_ratio : float
        Motor revolutions per drum revolution (> 0).

    Returns
    -------
    float
        Motor speed, rev/s.

    Examples
    --------
    >>> round(line_speed_to_motor_rps(1.0, 0.15, 10.0), 6)
    10.61033
    """
    _check_winch(drum_radius_m, gear_ratio)
    return v_mps / (2.0 * math.pi * drum_radius_m) * gear_ratio


def motor_rps_to_line_speed(rps: float, drum_radius_m: float, gear_ratio: float) -> float:
    """Motor speed to winch line speed, the inverse of :func:`line_speed_to_motor_rps`.

    ``v = rps / gear_ratio * 2 pi r``; used on ``Vel_Estimate`` (and, with revolutions for
    rev/s, on ``Pos_Estimate``: line length in m).

    Parameters
    ----------
    rps : float
        Motor speed, rev/s (positive paying out).
    drum_radius_m : float
        Drum radius r, m (> 0).
    gear_ratio : float
        Motor revolutions per drum revolution (> 0).

    Returns
    -------
    float
        Line speed, m/s.
    """
    _check_winch(drum_radius_m, gear_ratio)
    return rps / gear_ratio * 2.0 * math.pi * drum_radius_m


def turn_rate_to_motor_rps(rate_deg_s: float, gear_ratio: float) -> float:
    """Turntable rate to motor speed: ``motor rev/s = rate / 360 deg * gear_ratio``.

    Parameters
    ----------
    rate_deg_s : float
        Base turn rate, deg/s (clockwise seen from above = positive).
    gear_ratio : float
        Motor revolutions per turn of the base (> 0).

    Examples
    --------
    >>> turn_rate_to_motor_rps(3.0, 1200.0)
    10.0
    """
    _check_winch(1.0, gear_ratio)
    return rate_deg_s / 360.0 * gear_ratio


def motor_rev_to_turn_deg(rev: float, gear_ratio: float) -> float:
    """Turntable motor revolutions (or rev/s) to the base's turn, deg (or deg/s): the
    inverse of :func:`turn_rate_to_motor_rps`, used on ``Pos_Estimate`` and ``Vel_Estimate``.

    >>> motor_rev_to_turn_deg(100.0, 1200.0)
    30.0
    """
    _check_winch(1.0, gear_ratio)
    return rev / gear_ratio * 360.0


def _check_winch(drum_radius_m: float, gear_ratio: float) -> None:
    if not (math.isfinite(drum_radius_m) and drum_radius_m > 0.0):
        raise ValueError(f"drum radius must be a finite number > 0 m, got {drum_radius_m!r}")
    if not (math.isfinite(gear_ratio) and gear_ratio > 0.0):
        raise ValueError(f"gear ratio must be a finite number > 0, got {gear_ratio!r}")


class CanCodec:
    """Encode and decode the database's frames as ``can.Message`` objects.

    Parameters
    ----------
    db : Database, str or Path, optional
        A loaded database or a DBC path; default the packaged ``lta_hil.dbc``.

    Notes
    -----
    Encoding is strict: every signal of the message must be given, each a finite number
    (or a value-table name) inside the signal's DBC range [min, max]; anything else raises
    :class:`CanDatabaseError` naming the signal and its range. Values are never wrapped or
    saturated here: saturation is the sender's (the sensor model's) job.
    """

    def __init__(self, db: Database | str | Path | None = None, frame_type=None):
        # The frames built: can.Message, or a transport's own light frame type taking
        # (arbitration_id, is_extended_id, dlc, data) (the in-process bus's).
        self._frame_type = frame_type
        default = db is None
        if default:
            db = _default_database()
        elif not isinstance(db, Database):
            db = load_database(db)
        self.db: Database = db
        try:
            compiled = _default_compiled() if default else compile_database(db)
        except CodegenError as exc:
            raise CanDatabaseError(f"the CAN database cannot be compiled: {exc}") from None
        # the tables this codec's own (the codecs in them may be shared: they are frozen)
        self.compiled: dict[str, MessageCodec] = dict(compiled.by_name)
        self._by_id = dict(compiled.by_id)
        self._limits: dict[str, dict[str, tuple[float, float, str, frozenset[str]]]] = {}

    @property
    def names(self) -> list[str]:
        """The message names, in frame-id order."""
        return [m.name for m in sorted(self.db.messages, key=lambda m: m.frame_id)]

    def message(self, name: str) -> Message:
        """The cantools message ``name`` (UnknownFrame if absent)."""
        try:
            return self.db.get_message_by_name(name)
        except KeyError:
            raise UnknownFrame(f"no message {name!r} in the CAN database") from None

    def resolution(self, message: str, signal: str) -> float:
        """See :func:`resolution`."""
        return resolution(message, signal, self.db)

    def encode(self, name: str, signals: Mapping[str, Any]) -> can.Message:
        """Encode message ``name`` from physical signal values.

        Parameters
        ----------
        name : str
            DBC message name, e.g. ``"IMU_Attitude"``.
        signals : dict
            Every signal of the message, in the DBC's units: Python or numpy numbers, or
            value-table names (e.g. ``"CLOSED_LOOP_CONTROL"``).

        Returns
        -------
        can.Message
            Arbitration id, ``is_extended_id`` and DLC from the DBC.

        Raises
        ------
        UnknownFrame
            No such message.
        CanDatabaseError
            A signal missing, unknown, not a finite number, or outside its range.
        """
        msg = self.message(name)
        limits = self._limits.get(name)
        if limits is None:
            limits = self._limits[name] = {
                s.name: (
                    -math.inf if s.minimum is None else s.minimum,
                    math.inf if s.maximum is None else s.maximum,
                    f" {s.unit}" if s.unit else "",
                    frozenset(str(c) for c in (s.choices or {}).values()),
                )
                for s in msg.signals
            }
        if len(signals) != len(limits) or any(k not in limits for k in signals):
            missing = [k for k in limits if k not in signals]
            extra = [str(k) for k in signals if k not in limits]
            parts = [f"missing {', '.join(missing)}"] if missing else []
            parts += [f"unknown {', '.join(extra)}"] if extra else []
            raise CanDatabaseError(f"{name}: {'; '.join(parts)} (signals: {', '.join(limits)})")
        plain: dict[str, int | float | str] = {}
        for sname, value in signals.items():
            if isinstance(value, str):
                if value not in limits[sname][3]:
                    names = ", ".join(sorted(limits[sname][3])) or "none"
                    raise CanDatabaseError(
                        f"{name}.{sname}: {value!r} is not in its value table ({names})"
                    )
                plain[sname] = value  # a value-table name: cantools converts it
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise CanDatabaseError(f"{name}.{sname}: expected a number, got {value!r}")
            # plain Python numbers: cantools takes any other type (numpy's) for a choice
            value = int(value) if isinstance(value, numbers.Integral) else float(value)
            lo, hi, unit, _ = limits[sname]
            if not (lo <= value <= hi):  # also False for NaN
                if not math.isfinite(value):
                    raise CanDatabaseError(f"{name}.{sname}: {value} is not a finite number")
                raise CanDatabaseError(
                    f"{name}.{sname}: {value}{unit} is outside the signal's range "
                    f"[{lo}, {hi}]{unit}"
                )
            plain[sname] = value
        mc = self.compiled[name]
        for sname, value in plain.items():
            if isinstance(value, str):  # a value-table name: its raw number
                plain[sname] = msg.get_signal_by_name(sname).conversion.choice_to_number(value)
        # the checks above are cantools' strict ones, made stricter (exact bounds, finite)
        try:
            data = mc.pack(*(plain[s] for s in mc.signals))
        except (struct.error, OverflowError) as exc:
            raise CanDatabaseError(f"{name}: cannot encode: {exc}") from None
        return self._message(mc, data)

    def _message(self, mc: MessageCodec, data: bytes) -> can.Message:
        if self._frame_type is not None:
            return self._frame_type(mc.frame_id, mc.is_extended, mc.length, data)
        return can.Message(
            arbitration_id=mc.frame_id,
            is_extended_id=mc.is_extended,
            dlc=mc.length,
            data=data,
        )

    def frame(self, mc: MessageCodec, *values) -> can.Message:
        """The frame of compiled message ``mc`` from its physical values in signal order:
        the lean path of the firmware's own commands. Each value must lie inside its
        signal's range (CanDatabaseError otherwise, naming the signal)."""
        if not mc.in_range(values):
            sg, v = mc.out_of_range(values)
            i = mc.signals.index(sg)
            raise CanDatabaseError(
                f"{mc.name}.{sg}: {v} is outside the signal's range "
                f"[{mc.minimum[i]}, {mc.maximum[i]}]"
            )
        return self._message(mc, mc.pack(*values))

    def group_frames(self, codecs: list[MessageCodec]):
        """``frames(values) -> tuple of frames``: :meth:`frame` of each message of
        ``codecs`` in one generated call (:func:`~firmware.can.codegen.compile_group`,
        strict), ``values`` every message's values in signal order, one after another.
        A value outside its range raises :meth:`frame`'s CanDatabaseError."""
        picks, n = [], 0
        for mc in codecs:
            picks.append(list(range(n, n + len(mc.signals))))
            n += len(mc.signals)
        frame_type = self._frame_type or (
            lambda fid, ext, dlc, data: can.Message(
                arbitration_id=fid, is_extended_id=ext, dlc=dlc, data=data
            )
        )
        pack, _ = compile_group(codecs, picks, frame=frame_type, strict=True)

        def frames(values):
            try:
                return pack(values)
            except ValueError:  # frame() names the signal and its range
                return tuple(
                    self.frame(mc, *(values[k] for k in pick))
                    for mc, pick in zip(codecs, picks, strict=True)
                )

        return frames

    def classify(self, msg: can.Message) -> MessageCodec:
        """The compiled message of a received frame, after the checks that make it
        decodable (see :meth:`decode` for what raises what); ``mc.unpack(msg.data)`` then
        gives its values in signal order."""
        mc = self._by_id.get((msg.arbitration_id, bool(msg.is_extended_id)))
        if mc is None or msg.is_error_frame or msg.is_remote_frame or msg.is_fd:
            self._reject(msg, mc)
        data = msg.data
        if len(data) != mc.length or msg.dlc != mc.length:
            self._reject(msg, mc)
        return mc

    def _reject(self, msg: can.Message, mc: MessageCodec | None):
        """Raise the error that :meth:`decode` documents for a frame it cannot decode."""
        kind = "extended" if msg.is_extended_id else "standard"
        ident = (
            f"0x{msg.arbitration_id:08X}" if msg.is_extended_id else f"0x{msg.arbitration_id:03X}"
        )
        if msg.is_error_frame:
            raise BadFrame(f"error frame (id {ident})")
        if mc is None:
            raise UnknownFrame(f"unknown {kind} frame id {ident}")
        if msg.is_remote_frame:
            raise BadFrame(f"{mc.name} ({ident}): remote (RTR) frame, no data to decode")
        if msg.is_fd:
            raise BadFrame(f"{mc.name} ({ident}): CAN FD frame for a classic CAN message")
        raise BadFrame(
            f"{mc.name} ({ident}): {len(msg.data)} data bytes (DLC {msg.dlc}), expected {mc.length}"
        )

    def decode(self, msg: can.Message, decode_choices: bool = False) -> tuple[str, dict]:
        """Decode a received frame into ``(message name, {signal: physical value})``.

        Parameters
        ----------
        msg : can.Message
            The received frame.
        decode_choices : bool
            If True, value-table signals come back as cantools ``NamedSignalValue`` (they
            compare equal to their names); default numbers.

        Raises
        ------
        UnknownFrame
            The id (with its 11/29-bit kind) is not in the database.
        BadFrame
            An error frame, a remote frame, a CAN FD frame for a classic message, or a data
            length / DLC other than the DBC's.
        """
        mc = self.classify(msg)
        if decode_choices:
            m = self.db.get_message_by_name(mc.name)
            values = m.decode(bytes(msg.data), decode_choices=True, scaling=True)
            return mc.name, dict(values)
        return mc.name, dict(zip(mc.signals, mc.unpack(msg.data), strict=True))
