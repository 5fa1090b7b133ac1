"""Compile every kernel of the closed loop ahead of use (``wipservo compile``).

A fresh install compiles the closed loop at its first compiled run (numba, once; the
result is cached on disk: the package's ``__pycache__`` or ``NUMBA_CACHE_DIR``). CI images
and cluster workers build it ahead with :func:`compile_all`, so no run and no worker pays
the compile. The kernels (:data:`wipservo.sim._jit.KERNELS`): the episode kernel (one
recorded or unrecorded run, every hook kind), the parallel batch kernel, the stand-in
hooks and the rendered camera with the ROI detector; then the whole-image renderer and
detector (``render_view``, ``characterize``).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

__all__ = ["compile_all", "cold_kernels", "LOOP_KERNELS"]


def cold_kernels() -> list[str]:
    """The names of the closed loop's kernels that are neither compiled in this process
    nor in the on-disk cache (their first use compiles)."""
    from . import _jit

    return [name for name, k in _jit.KERNELS.items() if _jit.is_cold(k)]


#: The kernels every compiled run or study needs (the camera's only for rendered runs).
LOOP_KERNELS = ("episode", "batch", "no_controller", "no_camera")


def compile_all(progress: Callable[[str], None] | None = None,
                names: tuple[str, ...] | None = None) -> dict[str, float]:
    """Compile (or load from the cache) every kernel; seconds per kernel.

    Parameters
    ----------
    progress : callable, optional
        Called with each kernel's name before it compiles.
    names : tuple of str, optional
        Only these kernels of :data:`wipservo.sim._jit.KERNELS` (e.g.
        :data:`LOOP_KERNELS`), without the whole-image renderer and detector; default all.

    Returns
    -------
    dict
        ``{"import": s, "<kernel>": s, ..., "render_frame": s, "roi_detect_image": s}``.
    """
    say = progress or (lambda s: None)
    out: dict[str, float] = {}
    t0 = time.perf_counter()
    from . import _jit

    out["import"] = time.perf_counter() - t0
    for name, kernel in _jit.KERNELS.items():
        if names is not None and name not in names:
            continue
        say(name)
        t0 = time.perf_counter()
        kernel.dispatcher  # noqa: B018 - compiles, or loads from the cache
        out[name] = time.perf_counter() - t0
    if names is not None:
        return out
    from .view import pack_view

    _, camera, _, _, P, I = pack_view()
    from .episode import init_state

    X = init_state(P, I, np.zeros(9), 0)
    img = np.zeros((int(camera.height_px), int(camera.width_px)))
    say("render_frame")
    t0 = time.perf_counter()
    _jit.render_frame_kernel(P, X, img, True)
    out["render_frame"] = time.perf_counter() - t0
    say("roi_detect_image")
    t0 = time.perf_counter()
    _jit.roi_detect_image_kernel(P, X, img, np.zeros((5, 3)))
    out["roi_detect_image"] = time.perf_counter() - t0
    return out
