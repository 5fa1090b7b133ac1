"""Optional dependencies: one import helper and one error for a missing one.

Every import of an optional package goes through :func:`require`. When the package is
missing, :class:`MissingDependencyError` (an :class:`ImportError`) names it and the
``pip install 'wipservo[EXTRA]'`` line that installs it; the command line reports it as
bad input (exit 2, one line): the user's environment, not the program, lacks it.

=================  ========================  ===================================
module             package                   extra
=================  ========================  ===================================
cv2                opencv-python-headless    vision
mujoco             mujoco                    mujoco
gymnasium          gymnasium                 gym
dask.distributed   dask[distributed]         dask
pandas, pyarrow    pandas, pyarrow           data
imageio_ffmpeg     imageio-ffmpeg            video
control            control (python-control)  control
playwright         playwright                report
stable_baselines3  stable-baselines3         rl
=================  ========================  ===================================
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["MissingDependencyError", "require", "EXTRAS"]

#: module -> (pip package, wipservo extra)
EXTRAS: dict[str, tuple[str, str]] = {
    "cv2": ("opencv-python-headless", "vision"),
    "mujoco": ("mujoco", "mujoco"),
    "gymnasium": ("gymnasium", "gym"),
    "dask": ("dask[distributed]", "dask"),
    "dask.distributed": ("dask[distributed]", "dask"),
    "distributed": ("dask[distributed]", "dask"),
    "pandas": ("pandas", "data"),
    "pyarrow": ("pyarrow", "data"),
    "imageio_ffmpeg": ("imageio-ffmpeg", "video"),
    "control": ("control", "control"),
    "playwright": ("playwright", "report"),
    "playwright.sync_api": ("playwright", "report"),
    "cyclonedds": ("cyclonedds", "dds"),
    "stable_baselines3": ("stable-baselines3", "rl"),
    "stable_baselines3.common.vec_env": ("stable-baselines3", "rl"),
}


class MissingDependencyError(ImportError):
    """An optional dependency is not installed (a user-facing, one-line error).

    Parameters
    ----------
    module : str
        The module that failed to import (``"cv2"``).
    what : str
        What needs it (``"wipservo detect"``, ``"MP4 output"``).
    detail : str, optional
        Why the import failed when the package is installed but broken.
    """

    def __init__(self, module: str, what: str, detail: str | None = None) -> None:
        package, extra = EXTRAS.get(module, (module.split(".")[0], ""))
        fix = (f"pip install 'wipservo[{extra}]'" if extra else f"pip install {package}")
        if detail:
            msg = (f"{what} needs {package} (import {module}), which is installed but "
                   f"fails to import ({detail}); reinstall it: {fix}")
        else:
            msg = f"{what} needs {package}, an optional dependency not installed: {fix}"
        super().__init__(msg, name=module)
        self.module = module
        self.package = package
        self.extra = extra
        self.fix = fix

    def __str__(self) -> str:
        return str(self.args[0])


def require(module: str, what: str | None = None) -> ModuleType:
    """Import and return the optional ``module``, or raise :class:`MissingDependencyError`.

    Parameters
    ----------
    module : str
        Module name (a key of :data:`EXTRAS`, e.g. ``"cv2"``, ``"dask.distributed"``).
    what : str, optional
        What needs it, for the message (default: ``"this feature"``).

    Returns
    -------
    module
        The imported module.
    """
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        top = module.split(".")[0]
        missing = exc.name is None or exc.name.split(".")[0] == top
        raise MissingDependencyError(module, what or "this feature",
                                     None if missing else str(exc)) from None
    except ImportError as exc:  # installed but broken (e.g. a missing shared library)
        raise MissingDependencyError(module, what or "this feature", str(exc)) from None
