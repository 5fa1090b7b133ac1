"""wipservo: visual-servo velocity and pose control of a wheeled inverted pendulum.

Reference implementation of N. Gans and S. Hutchinson, "Visual Servo Velocity and Pose
Control of a Wheeled Inverted Pendulum through Partial-Feedback Linearization" (IROS 2006).
"""

from .params import CameraParams, LandmarkParams, WIPParams

__version__ = "0.1.0"

__all__ = ["CameraParams", "LandmarkParams", "WIPParams", "__version__"]
