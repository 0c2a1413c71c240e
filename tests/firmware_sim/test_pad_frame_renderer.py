"""The pad camera as the realtime camera process renders with it (`PadFrameRenderer`).

A realtime landing's frames come from a copy of the vehicle's camera in another process
(pickled there by `multiprocessing`'s spawn): they must be the frames the part renders in line
— same image, frame for frame, the sensor noise included.
"""

from __future__ import annotations

import pickle

import numpy as np

from firmware_sim.landing_config import LandingConfig
from firmware_sim.landing_vehicle import LandingVehicle
from firmware_sim.parts.pad_camera import PadFrameRenderer
from protocol.clock import SimClock
from protocol.frames import euler_zyx_to_R
from protocol.scheduler import Scheduler


def test_the_camera_process_renders_the_in_line_frames() -> None:
    v = LandingVehicle(LandingConfig(), Scheduler(SimClock()), lambda *a: None)
    renderer = pickle.loads(pickle.dumps(PadFrameRenderer(v.pad_camera())))
    assert renderer.camera_ids == (0,)
    in_line = v.camera.camera
    for yaw, p in ((0.4, (2.0, 1.0, -6.0)), (0.1, (0.3, -0.2, -2.0))):
        R = euler_zyx_to_R(yaw, 0.02, -0.01)
        (image,) = renderer.render(R, np.array(p), None)
        want = in_line.render(R, np.array(p)).image
        assert image.dtype == want.dtype and np.array_equal(image, want)
        assert image.std() > 5.0  # the pad is in view: not a blank frame
