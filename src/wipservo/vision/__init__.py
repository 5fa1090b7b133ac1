"""Vision layer: camera on the pitching body, landmark, interaction matrix, pitch correction.

Conventions (equations.md 0): h right, n down, from the principal point; rho > 0 leans
forward; omega CCW. Hot scalar kernels for compilation live in
:mod:`wipservo.vision._kernels` (re-exported here as ``*_point`` functions).
"""

from ._kernels import (
    bearing_point,
    camera_centre_point,
    in_image,
    pitch_correct_exact_point,
    pitch_correct_first_order_point,
    project_point,
    track_theta_error,
    triangulate_theta_candidates,
    triangulate_theta_error,
    wrap_angle,
)
from .camera import Projection, camera_pose, project_points, project_world_points, visible_mask
from .correction import PITCH_METHODS, pitch_correct
from .features import (
    FeatureTrack,
    bearing,
    depth_from_range,
    estimate_theta_candidates,
    estimate_theta_error,
    features_over_trajectory,
    h_only_ibvs,
    h_only_interaction_matrix,
    horizontal_features,
    theta_error_from_features,
)
from .interaction import (
    camera_twist_matrix,
    interaction_matrix,
    interaction_matrix_6dof,
    interaction_matrix_full,
)
from .landmark import (
    CENTRE,
    DOT_LABELS,
    MINUS_COLUMN,
    PLUS_COLUMN,
    landmark_dots,
    landmark_points,
    range_to_landmark,
    true_polar_pose,
)

__all__ = [
    "Projection", "camera_pose", "project_world_points", "project_points", "visible_mask",
    "pitch_correct", "PITCH_METHODS",
    "interaction_matrix", "interaction_matrix_full", "interaction_matrix_6dof",
    "camera_twist_matrix",
    "DOT_LABELS", "CENTRE", "PLUS_COLUMN", "MINUS_COLUMN", "landmark_dots", "landmark_points",
    "range_to_landmark", "true_polar_pose",
    "bearing", "depth_from_range", "horizontal_features", "h_only_interaction_matrix",
    "h_only_ibvs", "estimate_theta_error", "theta_error_from_features", "FeatureTrack",
    "features_over_trajectory",
    "project_point", "camera_centre_point", "in_image", "pitch_correct_exact_point",
    "pitch_correct_first_order_point", "bearing_point", "wrap_angle",
    "triangulate_theta_error", "triangulate_theta_candidates", "track_theta_error",
    "estimate_theta_candidates",
]
