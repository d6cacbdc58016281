"""The plant's side of the CAN contract: the DBC (loaded with cantools, as the firmware does)
and a python-can bus opened from a ``INTERFACE:CHANNEL`` specification.

plant_sim does not import the firmware: the DBC file is the contract, read here by path,
and compiled by the DBC's compiler ``firmware/can/codegen.py`` (the one module of the
firmware's tree the plant uses, as a C node would use the code that ``cantools
generate_c_source`` makes from the same DBC; it imports nothing of the project).
"""

from __future__ import annotations

import functools
from pathlib import Path

import can
import cantools
import numpy as np

from firmware.can.codegen import (
    FIELD_FLOAT,
    FIELD_INT,
    FIELD_INT_LINEAR,
    CodegenError,
    MessageCodec,
    compile_database,
    compile_frames_unpack,
    compile_slot_frames,
    field_layout,
)

from .errors import PlantError
from .jit import jit

#: The DBC the plant speaks (the firmware owns it; the one path plant_sim names).
DEFAULT_DBC = Path(__file__).resolve().parents[1] / "firmware" / "can" / "lta_hil.dbc"


def _bus_lost_errors() -> tuple[type[BaseException], ...]:
    errors: tuple[type[BaseException], ...] = (can.CanError, OSError)
    try:  # python-can-remote's client raises its own when the hub's socket closes
        from can_remote.websocket import WebsocketClosed
    except ImportError:
        return errors
    return (*errors, WebsocketClosed)


#: what a bus raises when the transport under it fails (a hub that was killed). The
#: firmware has the same tuple (``firmware.can.transport``): the two share only the DBC.
BUS_LOST_ERRORS = _bus_lost_errors()


def close_bus(bus) -> None:
    """Shut a bus down; if its transport is already gone (BUS_LOST_ERRORS), mark it shut
    so that python-can does not try again, with a traceback, when it is collected."""
    try:
        bus.shutdown()
    except BUS_LOST_ERRORS:
        bus._is_shutdown = True  # python-can's own flag, read by BusABC.__del__


class PlantCanError(PlantError):
    """A CAN database, bus specification or frame the plant cannot use."""


#: spec kind -> python-can interface; ``hub`` is the project's loopback relay, registered
#: with python-can as ``lta_hub`` by the entry point in pyproject.toml
INTERFACES = {"socketcan": "socketcan", "hub": "lta_hub", "remote": "remote", "virtual": "virtual"}
_FORMS = "socketcan:CHANNEL, hub:127.0.0.1:PORT, remote:ws://127.0.0.1:PORT/ or virtual:NAME"


def open_bus(spec: str) -> can.BusABC:
    """python-can bus from ``socketcan:vcan0``, ``hub:127.0.0.1:PORT``,
    ``remote:ws://127.0.0.1:PORT/`` or ``virtual:NAME`` (the interface and channel
    python-can itself takes; the hub's client refuses a host other than loopback)."""
    kind, sep, channel = spec.partition(":")
    if not sep or kind not in INTERFACES or not channel:
        raise PlantCanError(f"--can {spec!r}: expected {_FORMS}")
    if kind == "hub":
        host, sep, port = channel.rpartition(":")
        if not sep or not host or not port.isdigit():
            raise PlantCanError(f"--can {spec!r}: hub needs 127.0.0.1:PORT")
    interface = INTERFACES[kind]
    kwargs = {"receive_own_messages": False} if interface == "virtual" else {}
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except (OSError, can.CanError, ValueError, NotImplementedError) as exc:
        # NotImplementedError: python-can knows no such interface (entry point missing)
        raise PlantCanError(f"--can {spec!r}: cannot open the bus ({exc})") from None


@functools.cache
def turntable_node(path: str | None = None) -> int:
    """The turntable drive's ODrive node id, from the DBC (ODrive id = node << 5 | cmd)."""
    db = cantools.database.load_file(str(path or DEFAULT_DBC))
    return db.get_message_by_name("Turntable_Heartbeat").frame_id >> 5


def _load_database(path: Path):
    return cantools.database.load_file(str(path))


@functools.cache
def _default_database():
    """The default DBC, parsed once a process (as the firmware's ``_default_database``):
    nothing changes a loaded database, and a flight's codec is made without the parse."""
    return _load_database(DEFAULT_DBC)


@functools.cache
def _default_compiled():
    """The default DBC compiled, once a process (its codecs are frozen: every
    :class:`PlantCodec` of it shares them)."""
    return compile_database(_default_database())


class PlantCodec:
    """Encode and decode the DBC's frames (the codecs compiled from the DBC at load by
    :mod:`firmware.can.codegen`, byte for byte cantools'; saturating ranges)."""

    def __init__(self, path: str | Path | None = None, frame_type=None):
        path = Path(path) if path else DEFAULT_DBC
        # The frames built: can.Message, or a transport's own light frame type taking
        # (arbitration_id, is_extended_id, dlc, data) (the in-process bus's).
        self.frame_type = frame_type
        default = path == DEFAULT_DBC
        try:
            self.db = _default_database() if default else _load_database(path)
        except (OSError, cantools.database.UnsupportedDatabaseFormatError) as exc:
            raise PlantCanError(f"{path}: cannot load the CAN database ({exc})") from None
        try:
            compiled = _default_compiled() if default else compile_database(self.db)
        except CodegenError as exc:
            raise PlantCanError(f"{path}: cannot compile the CAN database ({exc})") from None
        self.by_name = {m.name: m for m in self.db.messages}
        self.by_id = {m.frame_id: m for m in self.db.messages}
        # this codec's own table (the codecs in it may be shared: they are frozen)
        self.compiled = dict(compiled.by_name)
        self._by_id = {c.frame_id: c for c in compiled.by_id.values()}
        self.unknown = 0
        self.bad = 0
        # (encoder estimates, heartbeat) of each drive node, for the lean per-period path
        self.drive_codecs = [
            (self.compiled[f"Winch{n}_Get_Encoder_Estimates"], self.compiled[f"Winch{n}_Heartbeat"])
            for n in (1, 2, 3)
        ]
        self.turntable_codecs = (
            self.compiled["Turntable_Get_Encoder_Estimates"],
            self.compiled["Turntable_Heartbeat"],
        )
        self.sync_codec = self.compiled["Plant_Sync"]
        if self.sync_codec.signals != ("Sim_Time_us", "Frame_Counter"):
            raise PlantCanError(
                f"{path}: Plant_Sync's signals are not (Sim_Time_us, Frame_Counter)"
            )
        self._sensor_codecs: dict[tuple[str, ...], list[MessageCodec]] = {}

    def sensor_codecs(self, names: tuple[str, ...]) -> list[MessageCodec]:
        """The compiled messages of ``names`` (cached per tuple of names)."""
        got = self._sensor_codecs.get(names)
        if got is None:
            got = self._sensor_codecs[names] = [self.compiled[n] for n in names]
        return got

    def encode(self, name: str, signals: dict) -> can.Message:
        """Frame of a message; values beyond a signal's range saturate at its limits, as
        a real sensor's output does (and a NaN is refused: PlantCanError)."""
        mc = self.compiled[name]
        return self.frame(mc, *(signals[s] for s in mc.signals))

    def frame(self, mc: MessageCodec, *values) -> can.Message:
        """Frame of compiled message ``mc`` from its values in signal order (saturating,
        a NaN refused): the sensors' lean path."""
        try:
            data = mc.pack_saturated(*values)
        except ValueError as exc:
            raise PlantCanError(str(exc)) from None
        return self.make_frame(mc, data)

    def make_frame(self, mc: MessageCodec, data: bytes):
        """The frame (``frame_type``, or ``can.Message``) of message ``mc`` with payload
        ``data``."""
        if self.frame_type is not None:
            return self.frame_type(mc.frame_id, mc.is_extended, len(data), data)
        return can.Message(arbitration_id=mc.frame_id, is_extended_id=mc.is_extended, data=data)

    def group_packer(self, codecs: list[MessageCodec], picks: list[list[int]]) -> GroupPacker:
        """``pack(values) -> frames`` of several messages at once, message ``i``'s signal
        ``j`` from ``values[picks[i][j]]`` (``values`` a float64 array): the frames
        :meth:`frame` makes one message at a time (saturating, a NaN refused:
        PlantCanError), their payloads made by one compiled call (:func:`pack_fields`,
        over the DBC's :func:`~firmware.can.codegen.field_layout`)."""
        make = self.frame_type
        if make is None:

            def make(frame_id, is_extended, _dlc, data):
                return can.Message(arbitration_id=frame_id, is_extended_id=is_extended, data=data)

        return GroupPacker(field_layout(codecs, picks), make)

    def frames_unpacker(self, codecs: list[MessageCodec]):
        """``unpack_frames(frames) -> tuple | None``: the values of a run of frames of the
        messages ``codecs``, in that order, decoded by one generated call
        (:func:`~firmware.can.codegen.compile_frames_unpack`; None when the run is not
        exactly such frames)."""
        return compile_frames_unpack(codecs)[0]

    def decode(self, msg: can.Message):
        """(name, signals) of a frame, or None (counted) for unknown, error or bad frames."""
        if msg.is_error_frame or msg.is_remote_frame or msg.is_fd:
            self.bad += 1
            return None
        mc = self._by_id.get(msg.arbitration_id)
        if mc is None or msg.is_extended_id != mc.is_extended:
            self.unknown += 1
            return None
        if len(msg.data) != mc.length:
            self.bad += 1
            return None
        return mc.name, dict(zip(mc.signals, mc.unpack(msg.data), strict=True))


class GroupPacker:
    """:meth:`PlantCodec.group_packer`'s packer: ``packer(values) -> frames``. Its tables
    (``fields``, ``limits``, ``lengths``: :func:`pack_fields`' arguments) and buffer
    ``buf`` are open to a compiled caller that packs into ``buf`` itself (the plant's
    sensor frames, :mod:`plant_sim.sensor_frames`), then takes the frames with
    :meth:`frames_packed`."""

    def __init__(self, layout, make):
        self.fields, self.limits, self.names = layout.fields, layout.limits, layout.names
        self.lengths = np.array([n for _, _, n in layout.frames], dtype=np.int64)
        self.buf = np.zeros(8 * len(layout.frames), dtype=np.uint8)
        self._frames, _ = compile_slot_frames(layout, make)

    def __call__(self, values):
        return self.frames_packed(self.pack(values))

    def pack(self, values) -> int:
        """:func:`pack_fields` of ``values`` into ``buf``; its answer (the first NaN
        signal, or -1)."""
        return pack_fields(values, self.fields, self.limits, self.lengths, self.buf)

    def frames_packed(self, nan: int) -> list:
        """The frames of ``buf`` as :func:`pack_fields` (returning ``nan``) left it:
        PlantCanError for the signal whose value was a NaN (``nan`` >= 0)."""
        if nan >= 0:
            raise PlantCanError(f"{self.names[nan]}: NaN cannot be encoded")
        return self._frames(self.buf.tobytes())


@jit
def pack_fields(values, fields, limits, lengths, buf):
    """The payloads of a :class:`~firmware.can.codegen.FieldLayout`'s frames into ``buf``
    (8 bytes a frame, little-endian, the unused bytes left as they are), each signal's
    value ``values[fields[k, 0]]`` saturated at its range and coded as its kind says
    (``FIELD_*``: the arithmetic of the codec's generated ``pack_saturated``, operation
    for operation; numpy's ``rint`` rounds half to even, as Python's ``round``). Returns
    the index of the first signal whose value is a NaN (nothing coded then), or -1.
    """
    n = fields.shape[0]
    for k in range(n):
        v = values[fields[k, 0]]
        if v != v:
            return k
    payload = np.zeros(lengths.shape[0], dtype=np.uint64)
    f32 = np.empty(1, dtype=np.float32)
    f64 = np.empty(1, dtype=np.float64)
    f32_bits, f64_bits = f32.view(np.uint32), f64.view(np.uint64)
    for k in range(n):
        v = values[fields[k, 0]]
        lo, hi = limits[k, 0], limits[k, 1]
        v = lo if v < lo else hi if v > hi else v
        kind, length = fields[k, 4], fields[k, 3]
        if kind == FIELD_INT or kind == FIELD_FLOAT:
            raw = v
        else:  # the linear kinds
            raw = (v - limits[k, 2]) / limits[k, 3]
        if kind == FIELD_INT or kind == FIELD_INT_LINEAR:
            bits = np.uint64(np.int64(np.rint(raw)))  # two's complement, then masked
        elif length == 32:
            f32[0] = raw
            bits = np.uint64(f32_bits[0])
        else:
            f64[0] = raw
            bits = f64_bits[0]
        if length < 64:
            bits &= (np.uint64(1) << np.uint64(length)) - np.uint64(1)
        payload[fields[k, 1]] |= bits << np.uint64(fields[k, 2])
    for i in range(lengths.shape[0]):
        p = payload[i]
        for b in range(lengths[i]):
            buf[8 * i + b] = np.uint8((p >> np.uint64(8 * b)) & np.uint64(0xFF))
    return -1
