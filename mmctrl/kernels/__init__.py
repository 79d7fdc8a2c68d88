"""The kernels: plain-Python loops on flat buffers, compiled (numba) or interpreted.

* :mod:`.layout`: declared buffer layouts (header slots, segments, views) and the
  reference row;
* :mod:`.family`: compiling several modules together (numba), the interpreted twin, the
  paths (``"compiled"``, ``"interpreted"``, ``"numpy"``) and which are available;
* :mod:`.sparse`: ``S x``, ``S^T x``, ``S^T M S`` and a small Cholesky solve, shared by
  the plant and the controllers;
* :mod:`.plant`: the true plant's RK4 stages (only :mod:`mmctrl.model.dynamics` and
  :mod:`mmctrl.plants.reduced` use it; controllers never do);
* :mod:`.ticks`: the controllers' ticks, one module per law family.

Importing this package imports neither numba nor Pinocchio.
"""

from __future__ import annotations

from .family import PATHS, Path, PathUnavailable, default_path, numba_available, resolve_path

__all__ = ["PATHS", "Path", "PathUnavailable", "default_path", "numba_available", "resolve_path"]
