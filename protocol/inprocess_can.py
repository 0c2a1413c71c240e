"""A python-can bus for nodes in one single-threaded process: frames handed over, not copied.

python-can's `virtual` interface is built for threads: each `send` deep-copies the frame for
every receiver, stamps it with the host's wall time and puts it through a locked
`queue.Queue`; `recv` takes it out through the lock again. On `protocol.wire.CanWire`, where
the wire already snapshots each frame when it is sent (so the sender may reuse its buffer),
that costs ~10 µs a frame and buys nothing: the scheduler calls the receiver on the same
thread, and nobody but the receiver holds the frame.

`InProcessCanBus` is a `can.BusABC` (python-can's API — `send`, `recv`, filters, `shutdown`,
what python-can's internal-API guide asks of an interface: `send` and `_recv_internal`). A
frame sent on a channel is appended, as it is, to every other node's receive deque on that
channel (a node does not hear itself unless `receive_own_messages`); `recv` pops the oldest.
The frame is marked `is_rx` and given the channel; its timestamp is the sender's (python-can's
`preserve_timestamps`: `CanWire` stamps session time, not the host's wall clock). Only for
one thread: there is no lock, and `recv` never waits (a timeout cannot bring a frame when the
sender is this thread).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import can

#: channel id → the receive deques of the nodes on it
_CHANNELS: dict[Any, list[deque[can.Message]]] = {}


class InProcessCanBus(can.BusABC):
    """One node on an in-process CAN channel (module docstring)."""

    def __init__(self, channel: Any = "sitl-can", receive_own_messages: bool = False,
                 **kwargs: Any) -> None:
        super().__init__(channel=channel, receive_own_messages=receive_own_messages, **kwargs)
        self.channel_id = channel
        self.channel_info = f"in-process CAN channel {channel!r}"
        self.receive_own_messages = receive_own_messages
        self._rx: deque[can.Message] = deque()
        self._nodes = _CHANNELS.setdefault(channel, [])
        self._nodes.append(self._rx)
        self._open = True

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Hand `msg` itself to every other node on the channel (the caller must not change
        it afterwards: `CanWire` sends a snapshot)."""
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        msg.channel = self.channel_id
        msg.is_rx = True
        own = self._rx
        for rx in self._nodes:
            if rx is not own or self.receive_own_messages:
                rx.append(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        rx = self._rx
        if not rx and timeout is None:
            raise can.CanOperationError("recv(timeout=None) on an empty in-process bus would "
                                        "wait forever: nothing can send while it waits")
        return (rx.popleft() if rx else None), False

    def shutdown(self) -> None:
        super().shutdown()
        if self._open:
            self._open = False
            # By identity: deques compare by content (two empty ones are equal).
            self._nodes[:] = [rx for rx in self._nodes if rx is not self._rx]
            if not self._nodes:
                _CHANNELS.pop(self.channel_id, None)
