"""One MAVLink component on the vehicle: its address, and what is addressed to it.

The parameter server and the command handler are both components of MCU2's radio
(`firmware_sim.mavlink_params`, `firmware_sim.mavlink_commands`): each takes only the
messages whose targets name it or broadcast (0), and counts the others it was shown.
"""

from __future__ import annotations


def addressed_to(target_system: int, target_component: int, sysid: int, compid: int) -> bool:
    """Whether a message with these targets is for component (sysid, compid); 0 = broadcast."""
    return target_system in (0, sysid) and target_component in (0, compid)


class AddressedComponent:
    """A component's address (`sysid`, `compid`: 1..255) and its count of messages that
    were for someone else (`ignored`)."""

    def __init__(self, sysid: int, compid: int) -> None:
        if not 0 < sysid <= 255 or not 0 < compid <= 255:
            raise ValueError(f"sysid/compid must be 1..255, got {sysid}/{compid}")
        self.sysid = sysid
        self.compid = compid
        self.ignored = 0

    def _for_us(self, target_system: int, target_component: int) -> bool:
        if addressed_to(target_system, target_component, self.sysid, self.compid):
            return True
        self.ignored += 1
        return False
