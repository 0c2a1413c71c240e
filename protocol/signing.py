"""MAVLink 2 message signing: key files, and telling *why* a signed link refused a frame.

Signing itself is pymavlink's (`MAVLink.signing`: `secret_key`, `link_id`, `timestamp`,
`sign_outgoing`, `allow_unsigned_callback`; `MAVLink.decode` verifies). This module adds
what a node needs around it:

* **Key files** (`--signing-key FILE` on `firmware-sim`, `groundstation run`, `sitl run`).
  The file holds a *passphrase* on its first line (UTF-8; the line end is not part of it);
  the 32-byte secret key is SHA-256 of the passphrase — MAVProxy's `signing setup
  PASSPHRASE` convention (and Mission Planner's/QGroundControl's), so the same passphrase
  signs a MAVProxy GCS link. A raw key may be given instead as ``hex:`` followed by 64 hex
  digits. The file should be readable only by its owner (not enforced).
* **Rejection causes** (`precheck`): ``unsigned`` (no signature block), ``replay`` (a
  timestamp not newer than that stream's last one: a recorded frame sent again),
  ``stale_signature`` (a new stream more than a minute behind the receiver's clock) and
  ``bad_signature`` (anything else that fails: wrong key, forged or corrupted signature).
* **A pymavlink pitfall** (`guarded_decode`): `MAVLink.check_signature` stores a new
  stream timestamp *before* it checks the signature, so one forged frame with timestamp
  2⁴⁸−1 would make every genuine frame after it a "replay" — a one-packet denial of
  service. `guarded_decode` restores the stream's timestamp when a frame fails.

Timestamps (units of 10 µs since 2015-01-01): a realtime node starts its outgoing
timestamp at the wall clock, so frames recorded in an earlier session are replays; lockstep
and in-process sessions start at a fixed value so their logs stay identical bit for bit
(and a key used for them must not be reused on a real link).
"""

from __future__ import annotations

import hashlib
import struct
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

MAVLINK_EPOCH_UNIX_S = 1_420_070_400  # 2015-01-01T00:00:00Z, the signing timestamp origin
NEW_STREAM_WINDOW = 6000 * 1000  # pymavlink accepts a new stream ≤ 60 s behind its clock
LOCKSTEP_TIMESTAMP = 1  # deterministic start for SimClock sessions
_SIG = struct.Struct("<BIH")  # link id, timestamp low 32, high 16 bits


class SigningKeyError(ValueError):
    """An unreadable or malformed signing key file."""


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte secret key of a passphrase: SHA-256, as MAVProxy's `signing setup`."""
    if not passphrase:
        raise SigningKeyError("empty signing passphrase")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def load_key_file(path: str | Path) -> bytes:
    """The secret key of a key file (see the module docstring for the format)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise SigningKeyError(f"signing key file {path}: {err}") from None
    line = text.splitlines()[0] if text else ""
    if line.startswith("hex:"):
        digits = line[4:].strip()
        try:
            key = bytes.fromhex(digits)
        except ValueError:
            raise SigningKeyError(f"signing key file {path}: bad hex key") from None
        if len(key) != 32:
            raise SigningKeyError(f"signing key file {path}: a hex key is 64 digits, "
                                  f"got {len(digits)}")
        return key
    try:
        return key_from_passphrase(line)
    except SigningKeyError as err:
        raise SigningKeyError(f"signing key file {path}: {err}") from None


def wallclock_timestamp() -> int:
    """Now as a signing timestamp (10 µs units since 2015-01-01)."""
    return int((time.time() - MAVLINK_EPOCH_UNIX_S) * 100_000)


def _is_signed(frame: bytes | bytearray) -> bool:
    return (len(frame) > 2 and frame[0] == mavlink2.PROTOCOL_MARKER_V2
            and bool(frame[2] & mavlink2.MAVLINK_IFLAG_SIGNED))


def stream_key(frame: bytes | bytearray) -> tuple[int, int, int] | None:
    """(link id, sysid, compid) of a signed v2 frame — pymavlink's stream key — else None."""
    if not _is_signed(frame) or len(frame) < mavlink2.HEADER_LEN_V2 + 13:
        return None
    return (frame[-13], frame[5], frame[6])


def _timestamp(frame: bytes | bytearray) -> int:
    _, lo, hi = _SIG.unpack(bytes(frame[-13:-6]))
    return lo + (hi << 32)


def precheck(signing: mavlink2.MAVLinkSigning, frame: bytes | bytearray) -> str:
    """The cause a frame would be refused for if its signature check fails (see above).

    Call before `decode`: pymavlink updates the stream table while it decodes.
    """
    key = stream_key(frame)
    if key is None:
        return "unsigned"
    ts = _timestamp(frame)
    last = signing.stream_timestamps.get(key)
    if last is not None and ts <= last:
        return "replay"
    if last is None and ts + NEW_STREAM_WINDOW < signing.timestamp:
        return "stale_signature"
    return "bad_signature"


def guarded_decode(mav: mavlink2.MAVLink, frame: bytearray) -> mavlink2.MAVLink_message:
    """`mav.decode(frame)`, undoing pymavlink's stream-timestamp update if it fails."""
    signing = mav.signing
    key = stream_key(frame) if signing.secret_key is not None else None
    if key is None:
        return mav.decode(frame)
    had = key in signing.stream_timestamps
    prev = signing.stream_timestamps.get(key)
    try:
        return mav.decode(frame)
    except Exception:
        if had:
            signing.stream_timestamps[key] = prev  # type: ignore[assignment]
        else:
            signing.stream_timestamps.pop(key, None)
        raise


def enable(mav: mavlink2.MAVLink, key: bytes, *, timestamp: int, link_id: int = 0,
           sign_outgoing: bool = True) -> None:
    """Turn signing on for a pymavlink `MAVLink` object: sign what it sends (with
    `sign_outgoing`) and refuse unsigned or badly signed frames it decodes."""
    if len(key) != 32:
        raise SigningKeyError(f"a MAVLink signing key is 32 bytes, got {len(key)}")
    s = mav.signing
    s.secret_key = bytes(key)
    s.link_id = link_id
    s.timestamp = timestamp
    s.sign_outgoing = sign_outgoing
    s.allow_unsigned_callback = None
