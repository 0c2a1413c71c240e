"""The vehicle's ingress ledgers (`protocol.rejections`) for summary.json.

Four ingresses on the aircraft: the modem uplink into MCU2's radio from its paired ground
radio (``modem_up``, judged datagram by datagram and message by message in `mcu2.radio`) and
from any other transmitter on the channel (``modem_up_unpaired``, judged the same way), the
IMU serial line into MCU1 (``imu``: a candidate frame is one input — CRC failures, and
samples beyond the IMU failsafe's limits, are rejections) and the CAN bus into both MCUs
(``can``: one frame, one input). The ground station adds its own (``gcs``, ``modem_down``,
``video``) in its report.
"""

from __future__ import annotations

from typing import Any

from protocol.rejections import IngressLedger


def vehicle_ledgers(vehicle: Any) -> list[IngressLedger]:
    """The ``modem_up``, ``modem_up_unpaired``, ``imu`` and ``can`` ledgers of a
    vehicle (`firmware_sim.vehicle_sim.build_vehicle`)."""
    m1, m2 = vehicle.mcu1, vehicle.mcu2
    imu = IngressLedger("imu")
    imu.reject("crc", m1.decoder.crc_errors)
    implausible = getattr(getattr(m1, "imu_fs", None), "implausible", 0)
    imu.reject("out_of_range", implausible)
    imu.accept(max(0, m1.decoder.frames - implausible))
    can = IngressLedger("can")
    for causes in (getattr(m1, "can_causes", {}), getattr(m2, "can_causes", {})):
        for cause, n in causes.items():
            can.reject(cause, n)
    delivered = sum(lk.stats.delivered for name, lk in vehicle.links.items()
                    if name.startswith("can_"))
    can.accept(max(0, delivered - can.rejected_total))
    return [vehicle.radio.uplink_ledger, vehicle.radio.unpaired_ledger, imu, can]


def ingress_block(ledgers: list[IngressLedger]) -> dict[str, dict[str, int]]:
    """``{ingress: {inputs, accepted, rejected}}`` — the totals the fuzzer adds up."""
    return {lg.ingress: {"inputs": lg.inputs, "accepted": lg.accepted,
                         "rejected": lg.rejected_total} for lg in ledgers}
