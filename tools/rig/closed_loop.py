"""The closed loop in one process: the same plant node and firmware as the rehearsal,
on an in-process python-can bus (``tools/rig/inproc_bus.py``: python-can's ``virtual`` bus
without its per-receiver copies), stepped period by period in one thread (lockstep).

``lta sim --scenario FILE`` runs this. The trajectory is the same, bit for bit, as the
multi-process run over the hub or vcan0 for the same scenario and parameters.
"""

from __future__ import annotations

import itertools
import math
import time
from pathlib import Path

import can

from firmware.can.database import CanCodec
from firmware.flight_controller import FlightController
from firmware.parameters import ParamStore
from plant_sim.hil_plant import PlantNode
from plant_sim.scenario import Scenario
from tools.rig.inproc_bus import Frame, InProcessBus

_channels = itertools.count()


def firmware_params(values: dict[str, float], rate: float) -> ParamStore:
    store = ParamStore()
    store.update({**values, "SCHED_LOOP_RATE": rate})
    return store


def mission_of(scenario: Scenario) -> list[tuple[float, float, float, float]]:
    return [(s.time, s.altitude, s.pitch, s.roll) for s in scenario.setpoints]


def _drainer(bus):
    """``drain() -> list``: every frame queued for ``bus`` now, in order (the in-process
    bus's own ``drain``; ``recv(0)`` until nothing comes on python-can's buses)."""
    if isinstance(bus, InProcessBus):
        return bus.drain
    return lambda: list(iter(lambda: bus.recv(0), None))


def run_in_process(
    scenario: Scenario,
    params: dict[str, float],
    out_dir: Path | None,
    *,
    duration: float | None = None,
    cmd_latency: int = 0,
    loop_delay_s: float = 0.0,
    autostart: bool = True,
    progress=None,
    on_period=None,
    attach=None,
    log_rate: float | None = None,
    tap_bus: bool = True,
    bus: str = "inproc",
) -> dict:
    """Run the scenario with the firmware in this process; returns the summaries.

    ``on_period(k, bus)``, if given, is called every period once the plant's frames of
    period k are on the bus, with a third client of the bus: whatever it sends reaches
    the firmware and the plant (the bad-input tests put junk frames there); with
    ``tap_bus`` False it gets None instead (a ground station that only needs the time).
    ``attach(fc)``, if given, is called with the flight controller before the run.
    ``log_rate`` (Hz), if given, thins both CSV logs (``truth.csv``, ``firmware_log.csv``)
    to that rate, for runs of hours. ``bus`` is the transport: ``"inproc"`` (the
    in-process bus with its light frames, :class:`tools.rig.inproc_bus.Frame`, default),
    ``"inproc-message"`` (the same bus carrying ``can.Message`` frames, as before the
    light frames) or ``"virtual"`` (python-can's virtual interface); the last two are the
    baselines ``lta bench loop`` measures it against, with the same trajectory.
    """
    channel = f"lta-inproc-{next(_channels)}"
    frame_type = None  # can.Message
    if bus == "inproc":
        make, frame_type = InProcessBus, Frame
    elif bus == "inproc-message":
        make = InProcessBus
    elif bus == "virtual":

        def make(ch):
            return can.Bus(interface="virtual", channel=ch, receive_own_messages=False)

    else:
        raise ValueError(f"bus {bus!r}: expected 'inproc', 'inproc-message' or 'virtual'")
    plant_bus = make(channel)
    fw_bus = make(channel)
    third = None
    if on_period is not None and tap_bus:
        third = make(channel)
    every = 1 if log_rate is None else max(1, int(round(scenario.control_rate / log_rate)))
    node = PlantNode(
        scenario, out_dir, cmd_latency=cmd_latency, truth_every=every, frame_type=frame_type
    )
    fc = FlightController(
        firmware_params(params, scenario.control_rate),
        fw_bus,
        codec=CanCodec(frame_type=frame_type),
        log_dir=out_dir,
        mission=mission_of(scenario),
        autostart=autostart,
        loop_delay_s=loop_delay_s,
        log_rate=log_rate,
    )
    if attach is not None:
        attach(fc)  # e.g. a MAVLink link, which registers its own tasks
    n = scenario.n_periods if duration is None else int(round(duration * scenario.control_rate))
    fw_drain, plant_drain = _drainer(fw_bus), _drainer(plant_bus)
    t0 = time.perf_counter()
    try:
        for k in range(n):
            node.begin_period(plant_bus)
            if on_period is not None:
                on_period(k, third)
                while third is not None and third.recv(0) is not None:
                    pass  # the tap's own copy of the traffic: not kept
            while frames := fw_drain():
                fc.on_frames(frames)
            while frames := plant_drain():
                node.receive_frames(frames)
            if not node.answered():
                raise RuntimeError(f"firmware did not answer sync {k}")
            node.end_period()
            if progress and k % int(scenario.control_rate * 10) == 0:
                progress(k / scenario.control_rate, n / scenario.control_rate)
    finally:
        node.close()
        fc.close()
        plant_bus.shutdown()
        fw_bus.shutdown()
        if third is not None:
            third.shutdown()
    wall = time.perf_counter() - t0
    return {
        "plant": node.summary(wall),
        "firmware": fc.status(),
        "wall_seconds": wall,
        "x_realtime": n * scenario.control_period / wall if wall > 0 else math.inf,
    }
