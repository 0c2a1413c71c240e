"""filterpy's `KalmanFilter`, imported without the rest of filterpy (start-up time).

`from filterpy.kalman import KalmanFilter` runs the packages' `__init__`s, which import every
subpackage and every filter filterpy offers (EKF, UKF, IMM, …) and, through them and
`filterpy.stats`, scipy.linalg, scipy.stats and scipy.ndimage: about 1 s of a session's
start-up on the 2-core machine (`python -X importtime`), for a filter that needs none of it.
Its module, `filterpy.kalman.kalman_filter`, imports only numpy, `filterpy.common`'s helpers
(`pretty_str`, `reshape_z`: no scipy) and `filterpy.stats.logpdf` (used only by the
likelihood properties, which nothing here reads).

So `KalmanFilter()` here imports that module with `filterpy`, `filterpy.kalman`,
`filterpy.common` and `filterpy.stats` registered as *deferred* packages: their `__init__`
runs only when a name they define is first asked for (PEP 562 module `__getattr__`), e.g. by
`from filterpy.kalman import ExtendedKalmanFilter` or when the likelihood calls `logpdf` —
then the package is exactly what a plain import gives. The class is filterpy's own, unchanged.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from types import ModuleType
from typing import Any

#: Names a deferred package loads for; other dunders (probes such as `__wrapped__`) do not.
_LOADING_DUNDERS = ("__all__", "__version__")


def _defer(name: str) -> ModuleType:
    """The package `name` registered without running its `__init__` (which runs in place,
    once, the first time an attribute it does not yet have is asked for)."""
    mod = sys.modules.get(name)
    if mod is not None:
        return mod
    spec = importlib.util.find_spec(name)
    if spec is None or spec.loader is None:
        raise ImportError(f"no module named {name!r}")
    mod = importlib.util.module_from_spec(spec)
    state = {"done": False}

    def __getattr__(attr: str) -> Any:  # noqa: N807 (PEP 562's name)
        if state["done"] or (attr.startswith("__") and attr not in _LOADING_DUNDERS):
            raise AttributeError(f"module {name!r} has no attribute {attr!r}")
        state["done"] = True
        del mod.__dict__["__getattr__"]
        spec.loader.exec_module(mod)  # type: ignore[union-attr]
        return getattr(mod, attr)

    mod.__dict__["__getattr__"] = __getattr__
    sys.modules[name] = mod
    parent, _, child = name.rpartition(".")
    if parent:
        setattr(importlib.import_module(parent), child, mod)
    return mod


def _lazy_logpdf(*args: Any, **kwargs: Any) -> Any:
    """filterpy.stats.logpdf, its package (scipy.stats) imported on first use."""
    stats = importlib.import_module("filterpy.stats.stats")
    return stats.logpdf(*args, **kwargs)


def _kalman_filter_class() -> type:
    done = sys.modules.get("filterpy.kalman.kalman_filter")
    if done is not None:
        return done.KalmanFilter
    _defer("filterpy")  # its __init__ imports every subpackage
    common, stats = _defer("filterpy.common"), _defer("filterpy.stats")
    _defer("filterpy.kalman")
    if "logpdf" not in stats.__dict__:
        stats.__dict__["logpdf"] = _lazy_logpdf
    if "reshape_z" not in common.__dict__:
        helpers = importlib.import_module("filterpy.common.helpers")
        common.__dict__["pretty_str"] = helpers.pretty_str
        common.__dict__["reshape_z"] = helpers.reshape_z
    return importlib.import_module("filterpy.kalman.kalman_filter").KalmanFilter


def KalmanFilter(dim_x: int, dim_z: int, dim_u: int = 0) -> Any:  # noqa: N802 (filterpy's name)
    """A `filterpy.kalman.KalmanFilter(dim_x, dim_z, dim_u)` (module notes)."""
    return _kalman_filter_class()(dim_x=dim_x, dim_z=dim_z, dim_u=dim_u)
