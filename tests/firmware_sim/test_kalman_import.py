"""The session's Kalman filters are filterpy's, imported without scipy (start-up time)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_the_session_filters_import_no_scipy_and_are_filterpys_class() -> None:
    out = _run("""
        import sys
        from tools.config import load_config
        from firmware_sim.mcu1.attitude_estimator import AttitudeEstimator
        from firmware_sim.mcu2.position_estimator import LatencyAwarePositionFilter
        from firmware_sim.mcu2.acceleration_observer import AccelerationObserver
        cfg = load_config()
        a = AttitudeEstimator(cfg.mcu1.estimator, 9.81)
        p = LatencyAwarePositionFilter(0.5, 0.01)
        o = AccelerationObserver(1.0, 0.01)
        print(sorted(m for m in sys.modules if m.split(".")[0] == "scipy"))
        from filterpy.kalman import KalmanFilter, ExtendedKalmanFilter  # the whole package
        print(all(type(x.kf) is KalmanFilter for x in (a, p, o)), ExtendedKalmanFilter.__name__)
    """)
    scipy_modules, same = out.splitlines()
    assert scipy_modules == "[]"
    assert same == "True ExtendedKalmanFilter"


def test_the_likelihood_still_works_loading_scipy_on_demand() -> None:
    out = _run("""
        import sys
        import numpy as np
        from firmware_sim.estimation.kalman import KalmanFilter
        kf = KalmanFilter(dim_x=2, dim_z=1)
        kf.F = np.array([[1.0, 1.0], [0.0, 1.0]])
        kf.H = np.array([[1.0, 0.0]])
        kf.predict()
        kf.update(np.array([1.0]))
        before = "scipy.stats" in sys.modules
        from scipy.stats import multivariate_normal
        ref = multivariate_normal.logpdf(kf.y, np.zeros(1), kf.S)
        print(before, abs(kf.log_likelihood - float(ref)) < 1e-12)
    """)
    assert out == "False True"
