"""Trial metrics as plain functions of the recorded time series."""

import numpy as np

from drake_push.sensing.tactile import ContactType


def contact_points_world(base_pose: np.ndarray, contact_l: np.ndarray,
                         contact_x: float) -> np.ndarray:
    """World positions (N, 2) of the contact points p_R + R(θ)·[contact_x, l]."""
    x, y, theta = np.asarray(base_pose, dtype=float).T
    c, s = np.cos(theta), np.sin(theta)
    return np.column_stack([x + c * contact_x - s * contact_l, y + s * contact_x + c * contact_l])


def contact_distances(base_pose, contact, target, contact_x: float) -> np.ndarray:
    """Distance (m) from the contact point to the target per sample; NaN where no contact."""
    contact = np.asarray(contact, dtype=float).reshape(-1, 2)
    points = contact_points_world(base_pose, contact[:, 1], contact_x)
    distance = np.linalg.norm(points - np.asarray(target, dtype=float), axis=1)
    return np.where(contact[:, 0] > ContactType.NONE, distance, np.nan)


def swept_angle_normalised(time: np.ndarray, theta: np.ndarray, t_end: float) -> float:
    """ΔΘ_norm = Σ|θ(t_i+1) − θ(t_i)| / (t_end − t_0) over the samples up to `t_end` (rad/s)."""
    keep = time <= t_end
    if keep.sum() < 2 or t_end <= time[0]:
        return 0.0
    return float(np.abs(np.diff(np.unwrap(theta[keep]))).sum() / (t_end - time[0]))


def mean_abs_l(contact: np.ndarray) -> float:
    """Mean |l| (m) over the samples with contact; NaN if there was none."""
    contact = np.asarray(contact, dtype=float).reshape(-1, 2)
    touching = contact[:, 0] > ContactType.NONE
    return float(np.abs(contact[touching, 1]).mean()) if touching.any() else float("nan")


def yaw_from_quaternion(wxyz: np.ndarray) -> np.ndarray:
    """Yaw (rad) of unit quaternions given as rows [w, x, y, z]."""
    w, x, y, z = np.asarray(wxyz, dtype=float).reshape(-1, 4).T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
