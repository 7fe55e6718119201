"""Which implementation of the compiled hot paths runs: ``"numba"`` (the kernels of
``core.ems._jit`` and ``core._markov_jit``) or ``"numpy"`` (their reference).

One switch for the energy-management kernels and the Markov walk: the environment variable
``HEV_ECMS_KERNELS`` if set, else ``ecms.kernels`` of config/ecms.yaml. A low module (it
imports only the configuration, and that inside :func:`_configured`) so that both users import
it without importing each other.
"""

from __future__ import annotations

import os
from functools import lru_cache

BACKENDS = ("numba", "numpy")
ENV = "HEV_ECMS_KERNELS"


@lru_cache(maxsize=1)
def _configured() -> str:
    from hev_ecms_ros.core.ems.params import load_ecms_params

    return load_ecms_params().ecms.kernels


def backend() -> str:
    """``"numba"`` or ``"numpy"``: $HEV_ECMS_KERNELS if set, else ``ecms.kernels``."""
    env = os.environ.get(ENV, "").strip()
    if env:
        if env not in BACKENDS:
            raise ValueError(f"{ENV}: must be one of {', '.join(BACKENDS)}, got {env!r}")
        return env
    return _configured()
