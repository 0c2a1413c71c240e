"""The in-process wires (`protocol.wire`: `SerialWire`, `CanWire`) alone on a `SimClock`
scheduler: what is written arrives, byte for byte and frame for frame, in order, at the time
the link model (`protocol.link`) gives — worked out here by hand:

    t_deliver = max(t_send, channel busy) + ⌈(n + overhead) · bits/byte · 10⁶ / baud⌉ µs
                + propagation

e.g. the IMU line's 26-byte frame at 115 200 baud 8N1: ⌈26·10·10⁶/115 200⌉ = 2257 µs; a CAN
frame of 8 data bytes counts ⌈(47 + 64) / 8⌉ = 14 bytes, at 500 kbit/s ⌈14·8·2⌉ = 224 µs.
Lost and duplicated messages are counted by the link and never (or twice) delivered.
"""

from __future__ import annotations

import can
import pytest

from protocol.clock import SimClock
from protocol.link import Channel, Link, LinkConfig
from protocol.scheduler import Scheduler
from protocol.wire import CanWire, SerialWire

IMU_LINE = LinkConfig(baud=115200, bits_per_byte=10, propagation_us=100)
CAN_BUS = LinkConfig(baud=500_000, bits_per_byte=8, propagation_us=0)
FRAME_26 = bytes(range(26))


def _serial(config: LinkConfig, url: str = "", seed: int = 0):
    sched = Scheduler(SimClock())
    got: list[tuple[int, bytes]] = []
    wire = SerialWire(Link("imu_serial", config, seed=seed), sched,
                      lambda t, b: got.append((t, b)), url=url)
    return sched, wire, got


@pytest.mark.parametrize("url", ["", "loop://"])
def test_serial_bytes_arrive_at_the_modelled_times_in_order(url: str) -> None:
    sched, wire, got = _serial(IMU_LINE, url)
    wire.write(1_000, FRAME_26)
    wire.write(1_500, FRAME_26[::-1])  # queued behind the first on the line
    wire.write(10_000, b"\x01\x02")  # the line is free again
    sched.run_until(2_000_000)
    ser26 = 2257  # ⌈26·10·10⁶ / 115 200⌉
    ser2 = 174  # ⌈2·10·10⁶ / 115 200⌉ = ⌈173.6⌉
    first = 1_000 + ser26 + 100
    second = (1_000 + ser26) + ser26 + 100
    third = 10_000 + ser2 + 100
    assert got == [(first, FRAME_26), (second, FRAME_26[::-1]), (third, b"\x01\x02")]
    assert wire.link.stats.sent == 3 and wire.link.stats.delivered == 3
    assert wire.link.stats.bytes == 54
    wire.close()


def test_nothing_arrives_before_its_time() -> None:
    sched, wire, got = _serial(IMU_LINE)
    wire.write(0, FRAME_26)
    sched.run_until(2_356)
    assert got == []
    sched.run_until(2_357)  # 2257 + 100
    assert got == [(2_357, FRAME_26)]


def test_no_baud_means_only_the_propagation_delay() -> None:
    sched, wire, got = _serial(LinkConfig(propagation_us=40_000))
    wire.write(5, b"abc")
    sched.run_until(10**6)
    assert got == [(40_005, b"abc")]


@pytest.mark.parametrize("url", ["", "loop://"])
def test_lost_serial_messages_are_counted_and_never_delivered(url: str) -> None:
    cfg = LinkConfig(baud=115200, bits_per_byte=10, loss="bernoulli", loss_probability=0.3)
    sched, wire, got = _serial(cfg, url, seed=4)
    for k in range(200):
        wire.write(k * 10_000, bytes([k % 256]) * 4)
    sched.run_until(10**7)
    st = wire.link.stats
    assert st.sent == 200 and st.lost + st.delivered == 200
    assert 30 <= st.lost <= 90  # Bernoulli(0.3) of 200: 60 ± 6.5 (σ)
    assert len(got) == st.delivered
    # What arrives is what was sent, in order, each 4 bytes late by ⌈40·10⁶/115 200⌉ = 348 µs.
    for t, data in got:
        k = (t - 348) // 10_000
        assert t == k * 10_000 + 348 and data == bytes([k % 256]) * 4
    assert [t for t, _ in got] == sorted(t for t, _ in got)


def test_a_duplicated_message_arrives_twice_one_serialisation_apart() -> None:
    cfg = LinkConfig(baud=115200, bits_per_byte=10, propagation_us=100,
                     duplicate_probability=1.0)
    sched, wire, got = _serial(cfg)
    wire.write(0, FRAME_26)
    sched.run_until(10**6)
    assert got == [(2_357, FRAME_26), (2_357 + 2257, FRAME_26)]
    assert wire.link.stats.duplicated == 1 and wire.link.stats.delivered == 1


def test_an_outage_loses_what_is_sent_inside_it() -> None:
    cfg = LinkConfig(propagation_us=10, outages_s=((0.001, 0.002),))
    sched, wire, got = _serial(cfg)
    for t in (500, 1_000, 1_999, 2_000):
        wire.write(t, b"x")
    sched.run_until(10**6)
    assert [t for t, _ in got] == [510, 2_010]
    assert wire.link.stats.outage_lost == 2


# -- CAN ---------------------------------------------------------------------------------------
def _can(config: LinkConfig = CAN_BUS, channel: Channel | None = None,
         sched: Scheduler | None = None, name: str = "can"):
    sched = sched or Scheduler(SimClock())
    got: list[tuple[int, can.Message]] = []
    wire = CanWire(Link(name, config, channel=channel), sched,
                   lambda t, m: got.append((t, m)))
    return sched, wire, got


def test_can_frames_arrive_whole_at_the_modelled_times_in_order() -> None:
    sched, wire, got = _can()
    a = can.Message(arbitration_id=0x110, data=bytes(range(8)), is_extended_id=False)
    b = can.Message(arbitration_id=0x111, data=b"\x07" * 8, is_extended_id=False)
    c = can.Message(arbitration_id=0x112, data=b"\x01\x02", is_extended_id=False)
    wire.send(1_000, a)
    wire.send(1_000, b)  # behind a on the bus
    wire.send(5_000, c)  # 2 data bytes: ⌈(47 + 16 + 7) / 8⌉ = 8 bytes, 128 µs
    a.data[0] = 0xFF  # the sender reusing its buffer does not change what is on the bus
    sched.run_until(10**6)
    assert [t for t, _ in got] == [1_224, 1_448, 5_128]
    assert [(m.arbitration_id, bytes(m.data), m.is_extended_id) for _, m in got] == [
        (0x110, bytes(range(8)), False), (0x111, b"\x07" * 8, False), (0x112, b"\x01\x02",
                                                                        False)]
    assert all(type(m) is can.Message for _, m in got)
    wire.close()


def test_both_directions_of_a_can_bus_share_the_medium() -> None:
    sched = Scheduler(SimClock())
    bus = Channel()
    _, one_two, got12 = _can(channel=bus, sched=sched, name="can_1to2")
    _, two_one, got21 = _can(channel=bus, sched=sched, name="can_2to1")
    msg = can.Message(arbitration_id=0x120, data=bytes(8), is_extended_id=False)
    one_two.send(0, msg)
    two_one.send(100, msg)  # the bus is busy with MCU1's frame until 224 µs
    sched.run_until(10**6)
    assert [t for t, _ in got12] == [224] and [t for t, _ in got21] == [448]
    one_two.close()
    two_one.close()


def test_a_lost_can_frame_is_counted_and_never_delivered() -> None:
    sched, wire, got = _can(LinkConfig(baud=500_000, bits_per_byte=8, loss="bernoulli",
                                       loss_probability=1.0))
    wire.send(0, can.Message(arbitration_id=0x110, data=bytes(8), is_extended_id=False))
    sched.run_until(10**6)
    assert got == [] and wire.link.stats.lost == 1
    wire.close()
