"""Plants the closed loop was not derived from (independent physics engines).

:mod:`wipservo.plants.mujoco` is the WIP as a MuJoCo multibody with wheel-ground contact
(optional extra ``mujoco``: ``pip install 'wipservo[mujoco]'``). Importing this package
does not import MuJoCo.
"""

from __future__ import annotations

__all__: list[str] = []
