"""One ledger of what each ingress took in and what it refused, by cause.

Every place where bytes or values from outside enter a computer of the session (an
*ingress*: the vehicle's modem port ``modem_up`` (what its paired ground radio sends;
``modem_up_unpaired``: any other transmitter heard on the channel), the ground station's modem port
``modem_down``, its GCS port ``gcs``, the video link ``video``, MCU1's IMU serial line
``imu``, the CAN bus ``can``) judges each *input* exactly once: it is accepted, or it is
rejected for one cause. ``summary.json`` reports the rejections as one flat dict
``rejected{"<ingress>.<cause>": n}``, so a fuzzer (``tools/fuzz.py``) can check that what it
sent adds up: inputs = accepted + Σ rejected, per ingress.

What an input is depends on the ingress: on a datagram link, a datagram from which no
MAVLink message could be decoded counts once (under the cause of its first failure), and
each decoded message counts once (accepted, or refused by the checks after decoding:
source, target, plausibility, signature). On byte streams (IMU serial, video) an input is a
candidate frame; on the CAN bus a frame.

Causes in use (a new one needs no registration, but keep the names short and documented
here):

    junk              bytes with no frame start in them
    crc               a frame whose checksum fails
    truncated         a frame cut off by the end of its datagram
    bad_frame         a malformed header, bad length or DLC, an unknown record
    unknown_id        a MAVLink message id the dialect does not know (unverifiable)
    unsigned          signing is on and the frame carries no signature
    bad_signature     a signature that does not verify (wrong key, forged)
    replay            a signature timestamp not newer than the stream's last one
    stale_signature   a new signed stream more than a minute behind the receiver's clock
    wrong_source      a sender (sysid) this node does not take commands/data from
    wrong_target      addressed to a system or component that is not here
    nan               a NaN or ±inf where a number is needed
    out_of_range      a finite value outside the plausibility limits
    stale_timestamp   a timestamp older than the plausibility window
    future_timestamp  a timestamp ahead of the receiver's clock beyond the window
    unsupported       a well-formed message this ingress does not take
    no_time_reference a time-stamped message where the receiver has no session time yet
                      (the ground station's GCS port before the first frame)
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping

INGRESSES = ("modem_up", "modem_up_unpaired", "modem_down", "gcs", "video", "imu", "can")


class Rejected(ValueError):
    """A value refused by an ingress check; `cause` is one of the causes above."""

    def __init__(self, cause: str, detail: str = "") -> None:
        super().__init__(f"{cause}: {detail}" if detail else cause)
        self.cause = cause


class IngressLedger:
    """Inputs, acceptances and rejections (by cause) of one ingress."""

    def __init__(self, ingress: str) -> None:
        self.ingress = ingress
        self.accepted = 0
        self.rejected: Counter[str] = Counter()

    def accept(self, n: int = 1) -> None:
        """Count `n` inputs taken in."""
        self.accepted += n

    def reject(self, cause: str, n: int = 1) -> None:
        """Count `n` inputs refused for `cause`."""
        if n:
            self.rejected[cause] += n

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    @property
    def inputs(self) -> int:
        """Every input judged so far (accepted + rejected)."""
        return self.accepted + self.rejected_total

    def keyed(self) -> dict[str, int]:
        """Rejections as ``{"<ingress>.<cause>": n}``, sorted by key."""
        return {f"{self.ingress}.{c}": n for c, n in sorted(self.rejected.items()) if n}


def merged(ledgers: Iterable[IngressLedger]) -> dict[str, int]:
    """The summary's ``rejected`` dict: every ledger's keyed rejections in one sorted dict."""
    out: Counter[str] = Counter()
    for ledger in ledgers:
        out.update(ledger.keyed())
    return dict(sorted(out.items()))


def accepted_by_ingress(ledgers: Iterable[IngressLedger]) -> dict[str, int]:
    """``{ingress: accepted inputs}`` — the other half of the fuzzer's sum."""
    out: Counter[str] = Counter()
    for ledger in ledgers:
        out[ledger.ingress] += ledger.accepted
    return dict(sorted(out.items()))


def total_for(rejected: Mapping[str, int], ingress: str) -> int:
    """Σ of the rejections of one ingress in a ``rejected`` dict."""
    prefix = ingress + "."
    return sum(n for k, n in rejected.items() if k.startswith(prefix))
