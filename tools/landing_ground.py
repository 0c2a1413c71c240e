"""The ground side of a landing session in this process: the pad vision on the video link.

A session's vehicle names its ground side (`ground_side`; the octorotor and the quadrotor
have none: their station is `groundstation.station.GroundStation`); `ground_side` builds it.
For the landing (`"pad_vision"`) it is the harness's ground station
(`groundstation.landing_station.LandingGroundStation` running `PadVision`) given the camera's
intrinsics and mount, the pad, the reference image at the desired pose (handed over once,
before the flight) and the noise study's σ from the same config; its bytes go to the
vehicle's radio (`radio_receive`), whose modem model carries them, at their send time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from firmware_sim.landing_config import landing_config_of
from firmware_sim.landing_vehicle import pad_camera_model, reference_image
from groundstation.landing_station import LandingGroundStation
from groundstation.landing_vision import PadVision, PadVisionParams
from protocol.scheduler import Scheduler


class PadVisionGround:
    """The landing's ground PC in an in-process session."""

    def __init__(self, vehicle: Any, sched: Scheduler) -> None:
        lc, lv = vehicle.landing_cfg, vehicle.landing
        params = PadVisionParams(K=lv.camera_K, R_BC=lv.R_BC,
                                 d0_m=lc.landing.reference_height_m, pad=lv.scene.pad,
                                 correspondence_noise_px=lc.noise.correspondence_px,
                                 velocity_noise_px_s=lc.noise.image_velocity_px_s,
                                 seed=lc.session.seed)
        self.vision = PadVision(params, vehicle.reference_image())
        self.processing_us = lc.groundstation.processing_us
        self.station = LandingGroundStation(self.vision, None, sched, vehicle.radio_receive,
                                            self.processing_us)

    def on_frame(self, exposure_us: int, arrival_us: int, images: tuple[np.ndarray, ...],
                 camera_ids: tuple[int, ...]) -> None:
        self.station.on_frame(exposure_us, arrival_us, images[0])

    def report(self) -> dict:
        """summary.json's ``vision``: frames, fixes and velocities sent, frames refused."""
        s = self.vision.stats
        return {"frames": s.frames, "fixes": s.fixes, "velocities": s.velocities,
                "not_found": s.not_found, "degenerate": s.degenerate,
                "modelled_processing_ms": self.processing_us / 1000.0}


GROUND_SIDES: dict[str, type] = {"pad_vision": PadVisionGround}


def write_pad_reference(path: Path, cfg: Any) -> None:
    """What `groundstation run --pad-reference` is handed once, before the flight: the
    camera's K and mount, d0, the noise study's σ and seed, the modelled processing time and
    the reference image — the same figures `PadVisionGround` takes in process."""
    lc = landing_config_of(cfg)
    cam = pad_camera_model(lc)
    np.savez(path, K=np.asarray(cam.K, dtype=float), R_BC=np.asarray(cam.R_BC, dtype=float),
             d0_m=lc.landing.reference_height_m,
             correspondence_noise_px=lc.noise.correspondence_px,
             velocity_noise_px_s=lc.noise.image_velocity_px_s, seed=lc.session.seed,
             processing_us=lc.groundstation.processing_us, reference=reference_image(lc, cam))


def pad_reference_args(out: Path, config: str | None, overrides: list[str]) -> list[str]:
    """The station's `--pad-reference` arguments for a landing session (DIR/pad_reference.npz
    written), none for another kind or a config the children will refuse."""
    from protocol.config import ConfigError
    from tools.config import load_config

    try:
        cfg = load_config(config, overrides)
    except ConfigError:
        return []
    if getattr(cfg.vehicle, "kind", None) != "landing":
        return []
    out.mkdir(parents=True, exist_ok=True)
    write_pad_reference(out / "pad_reference.npz", cfg)
    return ["--pad-reference", str(out / "pad_reference.npz")]


def ground_side(vehicle: Any, sched: Scheduler) -> PadVisionGround | None:
    """The ground side the vehicle names (None: the session's `GroundStation`, if any)."""
    name = getattr(vehicle, "ground_side", None)
    return None if name is None else GROUND_SIDES[name](vehicle, sched)
