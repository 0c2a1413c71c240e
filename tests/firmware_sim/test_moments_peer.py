"""The point interaction matrix and the landmark projection against a peer implementation.

machinevision-toolbox-python (Peter Corke's, PyPI) computes the point-feature Jacobian in
`CentralCamera.visjac_p` and projects world points in `CentralCamera.project_point`. It pulls
in the non-headless opencv-python, which must stay out of the project's own environment, so
the test builds it its own virtual environment at ``.venv-mvtb/`` (gitignored), reused while
it holds a working install, and runs the peer there on the same inputs. When the environment
cannot be built (no network, pip fails, time box exceeded) the test is skipped with the reason;
``SITL_SKIP_MVTB=1`` skips it outright. Marked peer: the first build takes ~30 s and every run
imports the toolbox (~5 s). The always-on check is the finite-difference suite in
test_image_moments.py.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from firmware_sim.control.image_moments import point_interaction_matrix
from firmware_sim.vehicle.landmarks import (
    DEFAULT_LANDMARKS_W,
    DownwardCameraSpec,
    normalised_points,
    project_landmarks,
)

ROOT = Path(__file__).resolve().parents[2]
VENV = ROOT / ".venv-mvtb"
READY = VENV / ".installed"  # written only after a complete, importable install
INSTALL_TIMEOUT_S = 600.0
PACKAGE = "machinevision-toolbox-python"

pytestmark = pytest.mark.peer

PEER = r"""
import json, sys
import numpy as np
from machinevisiontoolbox import CentralCamera
from spatialmath import SE3
q = json.load(sys.stdin)
c = q["camera"]
cam = CentralCamera(f=c["f"], pp=(c["cx"], c["cy"]), imagesize=(c["w"], c["h"]), rho=1)
out = {"visjac": [], "project": []}
for case in q["visjac"]:
    J = cam.visjac_p(np.array(case["uv"]).T, case["depth"])
    out["visjac"].append(np.asarray(J).tolist())
for case in q["project"]:
    T = SE3.Rt(np.array(case["R_WC"]), case["c_W"])
    uv = cam.project_point(np.array(case["P"]).T, pose=T)
    out["project"].append(np.asarray(uv).T.tolist())
json.dump(out, sys.stdout)
"""


def _python() -> Path:
    return VENV / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def _installed() -> bool:
    if not READY.exists() or not _python().exists():
        return False
    try:
        r = subprocess.run([str(_python()), "-c", "import machinevisiontoolbox"],
                           capture_output=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("ERROR")]
    return (errors or lines or ["(no output)"])[-1]


@pytest.fixture(scope="module")
def peer_python() -> Path:
    """The interpreter of the peer's own venv (built on first use)."""
    if os.environ.get("SITL_SKIP_MVTB", "") not in ("", "0"):
        pytest.skip("SITL_SKIP_MVTB is set")
    if not _installed():
        shutil.rmtree(VENV, ignore_errors=True)
        r = subprocess.run([sys.executable, "-m", "venv", str(VENV)],
                           capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            pytest.skip(f"cannot create a venv for {PACKAGE}: {_last_line(r.stderr + r.stdout)}")
        env = dict(os.environ, PIP_NO_INPUT="1", PIP_DISABLE_PIP_VERSION_CHECK="1")
        env.pop("PYTHONPATH", None)
        try:
            r = subprocess.run([str(_python()), "-m", "pip", "install", "--quiet", PACKAGE],
                               capture_output=True, text=True, timeout=INSTALL_TIMEOUT_S,
                               env=env)
        except subprocess.TimeoutExpired:
            pytest.skip(f"pip install {PACKAGE} exceeded {INSTALL_TIMEOUT_S:.0f} s")
        if r.returncode != 0:
            pytest.skip(f"pip install {PACKAGE} failed: {_last_line(r.stderr + r.stdout)}")
        READY.write_text(PACKAGE + "\n")
        if not _installed():
            READY.unlink(missing_ok=True)
            pytest.skip(f"{PACKAGE} installed but does not import")
    return _python()


def _run_peer(python: Path, query: dict) -> dict:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    r = subprocess.run([str(python), "-c", PEER], input=json.dumps(query), capture_output=True,
                       text=True, timeout=300, env=env)
    assert r.returncode == 0, f"peer failed: {_last_line(r.stderr)}"
    return json.loads(r.stdout)


def test_point_jacobian_and_projection_agree_with_machinevision_toolbox(peer_python):
    spec = DownwardCameraSpec()
    cam = spec.camera()
    rng = np.random.default_rng(15)
    visjac_cases = []
    for _ in range(5):
        uv = rng.uniform((10, 10), (310, 230), size=(4, 2))
        depth = rng.uniform(0.3, 6.0, size=4)
        visjac_cases.append({"uv": uv.tolist(), "depth": depth.tolist()})
    poses = [  # body poses over the landmarks: A, B and a tilted one
        (np.eye(3), np.array([0.0, 0.0, 0.5])),
        (Rotation.from_euler("z", 0.2 * np.pi).as_matrix(), np.array([0.5, 0.5, 5.5])),
        (Rotation.from_rotvec([0.12, -0.08, 0.7]).as_matrix(), np.array([0.1, -0.2, 1.2])),
    ]
    project_cases = []
    for R_WB, p_WB in poses:
        R_CW, t_CW = cam.world_to_camera(R_WB, p_WB)
        project_cases.append({"R_WC": R_CW.T.tolist(), "c_W": (-R_CW.T @ t_CW).tolist(),
                              "P": np.asarray(DEFAULT_LANDMARKS_W).tolist()})
    query = {"camera": {"f": spec.fx, "cx": cam.cx, "cy": cam.cy, "w": spec.width,
                        "h": spec.height},
             "visjac": visjac_cases, "project": project_cases}
    peer = _run_peer(peer_python, query)

    for case, J_peer in zip(visjac_cases, peer["visjac"], strict=True):
        xy = normalised_points(cam, np.array(case["uv"]))
        # Normalised-coordinate rows → pixel rows: ẋ_px = f·ẋ (K[:2, :2] has no skew).
        f_rows = np.tile([cam.fx, cam.fy], 4).reshape(-1, 1)
        J_ours = f_rows * point_interaction_matrix(xy, np.array(case["depth"]))
        J_peer = np.array(J_peer)
        err = np.max(np.abs(J_ours - J_peer))
        assert err <= 1e-9 * np.max(np.abs(J_peer)), f"visjac_p differs by {err:.3g}"
    for (R_WB, p_WB), uv_peer in zip(poses, peer["project"], strict=True):
        view = project_landmarks(cam, DEFAULT_LANDMARKS_W, R_WB, p_WB)
        assert view.all_visible
        np.testing.assert_allclose(view.uv, np.array(uv_peer), atol=1e-9)
