"""In real time the firmware's loop clock starts at the first frame heard on the bus, or
after ``SCHED_BOOT_WAIT`` seconds of silence, whichever comes first (``0``: at once).

Why: the launcher starts the plant process once the firmware's bus is open. A loop started
at once met that process's start-up (imports, compiled kernels loaded) on the same two
cores: the control task's first ticks took 4 ms of wall time for 0.2-0.3 ms of CPU, over
its 3 ms budget (``lta bench loop`` prints both starts).

The firmware runs against python-can's ``virtual`` bus (its ``recv`` waits, as a real
transport's does); a peer on the same channel sends one frame of an id the DBC does not
define, from a thread, after a delay. Each run is 5 ticks (``duration_s`` 0.05 s).
"""

import threading
import time

import can
import pytest
from rig_files import DATA

from firmware.flight_controller import FlightController
from firmware.parameters import read_parm
from plant_sim.scenario import load_scenario
from tools.rig.closed_loop import firmware_params

SHORT = DATA / "short.toml"
pytestmark = pytest.mark.realtime  # paced by the wall clock: run apart from the load
UNKNOWN_ID = 0x7F0  # not in firmware/can/lta_hil.dbc (checked below)


@pytest.fixture(scope="module")
def values(rig_params):
    gains, rig = rig_params(SHORT)
    return {**read_parm(gains), **read_parm(rig)}


def fly(values, boot_wait_s: float, frame_after_s: float | None, channel: str):
    """Run the real-time loop for 5 ticks; returns (wall seconds, controller)."""
    sc = load_scenario(SHORT)
    bus = can.Bus(interface="virtual", channel=channel)
    peer = can.Bus(interface="virtual", channel=channel)
    fc = FlightController(
        firmware_params({**values, "SCHED_BOOT_WAIT": boot_wait_s}, sc.control_rate),
        bus,
        realtime=True,
    )
    assert UNKNOWN_ID not in {m.frame_id for m in fc.codec.db.messages}
    sender = None
    if frame_after_s is not None:

        def send_later():
            time.sleep(frame_after_s)
            peer.send(can.Message(arbitration_id=UNKNOWN_ID, is_extended_id=False, data=b"x"))

        sender = threading.Thread(target=send_later)
    try:
        t0 = time.monotonic()
        if sender is not None:
            sender.start()
        fc.run_realtime(duration_s=0.05)
        wall = time.monotonic() - t0
    finally:
        if sender is not None:
            sender.join()
        bus.shutdown()
        peer.shutdown()
    return wall, fc


def test_the_clock_starts_at_the_first_frame_which_is_handled(values):
    wall, fc = fly(values, boot_wait_s=20.0, frame_after_s=0.4, channel="boot-frame")
    assert wall >= 0.4  # it waited for the frame ...
    assert wall < 10.0  # ... and not for the whole SCHED_BOOT_WAIT
    assert fc.scheduler.stats.ticks == 5
    assert fc.counters.unknown_frames == 1  # the first frame is handled, not dropped
    # the clock's zero is the frame's arrival: the first tick is due then, not 0.4 s late
    assert fc.scheduler.stats.first_tick_us < 100_000


def test_silence_starts_the_clock_after_the_boot_wait(values):
    wall, fc = fly(values, boot_wait_s=0.5, frame_after_s=None, channel="boot-silent")
    assert wall >= 0.5
    assert fc.scheduler.stats.ticks == 5
    assert fc.counters.unknown_frames == 0


def test_a_boot_wait_of_zero_starts_the_clock_at_once(values):
    # the frame comes after the loop's 5 ticks would have ended had it waited for it
    wall, fc = fly(values, boot_wait_s=0.0, frame_after_s=3.0, channel="boot-at-once")
    assert wall < 3.0
    assert fc.scheduler.stats.ticks == 5
    assert fc.counters.unknown_frames == 0
