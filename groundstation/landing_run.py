"""`groundstation run --pad-reference FILE`: seed 003's ground PC as a process.

The simulator's frames (one downward camera, camera id 0) come over the video stream; each
goes through the pad vision (`landing_station.LandingGroundStation.fix_datagram`) and its
VISION_SPEED_ESTIMATE + LANDING_TARGET go up the modem as one datagram, started `processing_us`
after the frame's arrival — the DONE record tells the vehicle that start time, which enters
its radio's modem model, as in process (in realtime the datagram goes up when the vision
is done, on the host's clock). TICKs are answered with an empty DONE; the vehicle's
END ends the loop. What the station knows of the camera, the pad's reference image and the
noise study is handed over once, before the flight, in FILE (`write_pad_reference` in
`tools.landing_ground`: K, R_BC, d0, σ px and px/s, the seed, processing_us, the reference
image; the pad is the default `protocol.landing_pad.LandingPadGeometry`). At the end it
writes `groundstation.json` (frames, fixes, velocities, pad not found, degenerate).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from groundstation.frame_feed import SimVideoFeed
from groundstation.landing_station import LandingGroundStation
from groundstation.landing_vision import PadVision, PadVisionParams
from protocol.frame_port import FramePort
from protocol.shutdown import StopRequest
from protocol.video_link import Tick, VideoStreamDecoder

PAD_REFERENCE_KEYS = ("K", "R_BC", "d0_m", "correspondence_noise_px", "velocity_noise_px_s",
                      "seed", "processing_us", "reference")


def load_pad_station(path: str | Path) -> LandingGroundStation:
    """The pad station of a reference file (ValueError naming what is missing or wrong)."""
    try:
        with np.load(path) as z:
            d = {k: z[k] for k in PAD_REFERENCE_KEYS}
    except (OSError, ValueError) as exc:
        raise ValueError(f"--pad-reference {path}: not a pad reference file ({exc})") from None
    except KeyError as exc:
        raise ValueError(f"--pad-reference {path}: no {exc} in it") from None
    params = PadVisionParams(K=d["K"], R_BC=d["R_BC"], d0_m=float(d["d0_m"]),
                             correspondence_noise_px=float(d["correspondence_noise_px"]),
                             velocity_noise_px_s=float(d["velocity_noise_px_s"]),
                             seed=int(d["seed"]))
    return LandingGroundStation(PadVision(params, d["reference"]), None, None, None,
                                int(d["processing_us"]))


def run_pad_station(station: LandingGroundStation, video: tuple[str, int], modem: FramePort,
                    out: Path | None, stop: StopRequest, lockstep: bool = True) -> dict:
    """Serve one session (module docstring); return groundstation.json's content. Realtime
    (`lockstep` False): each fix goes up as soon as the vision has made it, no DONE."""
    decoder = VideoStreamDecoder()
    feed = SimVideoFeed.connect(*video, decoder, lambda: decoder.ledger.reject("unsupported"),
                                stopped=lambda: stop.requested)
    ended, datagrams = "interrupted", 0
    try:
        while feed is not None and not stop.requested:
            items = feed.poll()
            for rec in items:
                if rec is None:
                    ended = "completed"
                    break
                if isinstance(rec, Tick):
                    feed.done(rec.seq, [], None)
                    continue
                got = station.fix_datagram(rec.exposure_us, rec.arrival_us, rec.images[0])
                if got is not None:
                    modem.write(got[1])
                    datagrams += 1
                if lockstep:
                    feed.done(rec.seq, [] if got is None else [got[0]], None)
            if ended == "completed":
                break
    finally:
        if feed is not None:
            feed.close()
        modem.close()
    s = station.vision.stats
    report = {"ended": ended, "frame_source_error": getattr(feed, "error", None),
              "vision": {"frames": s.frames, "fixes": s.fixes, "velocities": s.velocities,
                         "not_found": s.not_found, "degenerate": s.degenerate,
                         "modelled_processing_ms": station.processing_us / 1000.0},
              "uplink_datagrams": datagrams, "rejected": decoder.ledger.keyed()}
    if out is not None:
        (out / "groundstation.json").write_text(json.dumps(report, indent=2) + "\n")
    return report
