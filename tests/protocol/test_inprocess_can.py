"""`protocol.inprocess_can.InProcessCanBus`, the python-can bus `CanWire` uses by default: the
python-can API (`send`, `recv`, filters, `shutdown`) with frames handed over, not copied —
checked against python-can's own `virtual` interface, which the wire used before."""

from __future__ import annotations

import can
import pytest

from protocol.clock import SimClock
from protocol.inprocess_can import InProcessCanBus
from protocol.link import Link, LinkConfig
from protocol.scheduler import Scheduler
from protocol.wire import CanWire


def _frame(i: int) -> can.Message:
    return can.Message(arbitration_id=0x100 + i, data=bytes([i] * 8), is_extended_id=False)


def test_a_frame_reaches_the_other_nodes_in_order_never_the_sender() -> None:
    a, b, c = (InProcessCanBus(channel="t-order") for _ in range(3))
    other = InProcessCanBus(channel="t-order-elsewhere")
    frames = [_frame(i) for i in range(3)]
    for f in frames:
        a.send(f)
    assert isinstance(a, can.BusABC)
    for node in (b, c):
        got = [node.recv(timeout=0) for _ in range(3)]
        assert [g.arbitration_id for g in got] == [0x100, 0x101, 0x102]
        assert all(g.is_rx and g.channel == "t-order" for g in got)
        assert node.recv(timeout=0) is None
    assert a.recv(timeout=0) is None  # no receive_own_messages
    assert other.recv(timeout=0) is None  # another channel hears nothing
    assert b.recv(timeout=0) is None
    for bus in (a, b, c, other):
        bus.shutdown()


def test_the_frame_is_handed_over_not_copied_and_filters_still_apply() -> None:
    tx, rx = InProcessCanBus(channel="t-filters"), InProcessCanBus(channel="t-filters")
    f = _frame(1)
    tx.send(f)
    assert rx.recv(timeout=0) is f  # the same object: the sender must not reuse it
    rx.set_filters([{"can_id": 0x102, "can_mask": 0x7FF, "extended": False}])
    tx.send(_frame(1))
    tx.send(_frame(2))
    # python-can's software filter (BusABC.recv): with timeout 0 one frame is looked at per
    # call — the refused one makes that call return None, as on python-can's virtual bus.
    assert rx.recv(timeout=0) is None
    got = rx.recv(timeout=0)
    assert got is not None and got.arbitration_id == 0x102
    assert rx.recv(timeout=0) is None
    tx.shutdown()
    rx.shutdown()


def test_waiting_forever_and_a_closed_bus_are_errors() -> None:
    tx, rx = InProcessCanBus(channel="t-closed"), InProcessCanBus(channel="t-closed")
    with pytest.raises(can.CanOperationError, match="wait forever"):
        rx.recv(timeout=None)
    rx.shutdown()
    tx.send(_frame(0))  # nobody left on the channel: nothing to deliver, no error
    tx.shutdown()
    with pytest.raises(can.CanOperationError):
        tx.send(_frame(0))


@pytest.mark.parametrize("config", [
    LinkConfig(baud=500_000, bits_per_byte=8),
    LinkConfig(baud=500_000, bits_per_byte=8, jitter="normal", jitter_mean_us=50,
               jitter_std_us=40, duplicate_probability=0.3, loss="bernoulli",
               loss_probability=0.2)])
def test_can_wire_delivers_the_same_frames_at_the_same_times_as_over_virtual(config) -> None:
    """The in-process bus changes nothing a receiver sees but the stamp: same frames (each
    a plain `can.Message` of its own, also a duplicate), same times, as python-can's
    virtual interface."""
    runs = {}
    for interface in ("inprocess", "virtual"):
        sched = Scheduler(SimClock())
        got: list[tuple[int, can.Message]] = []
        wire = CanWire(Link("can", config, seed=3), sched,
                       lambda t, m, got=got: got.append((t, m)),
                       interface=interface)
        msg = _frame(0)
        for i in range(200):
            msg.data[0] = i % 256  # the sender reuses its buffer
            wire.send(i * 300, msg)
        sched.run_until(10**6)
        wire.close()
        assert all(type(m) is can.Message for _, m in got)
        assert len({id(m) for _, m in got}) == len(got)
        if interface == "inprocess":  # stamped with the delivery's session time
            assert all(m.timestamp == t / 1e6 for t, m in got)
        runs[interface] = [(t, m.arbitration_id, bytes(m.data), m.dlc, m.is_extended_id)
                           for t, m in got]
    assert runs["inprocess"] == runs["virtual"]
    assert len(runs["inprocess"]) > 100


def test_a_node_leaving_the_channel_leaves_the_others_connected() -> None:
    a, b, c = (InProcessCanBus(channel="t-leave") for _ in range(3))
    b.shutdown()  # its (empty) receive queue equals the others' by content: removed by identity
    a.send(_frame(5))
    assert c.recv(timeout=0).arbitration_id == 0x105
    c.send(_frame(6))
    assert a.recv(timeout=0).arbitration_id == 0x106
    a.shutdown()
    c.shutdown()
