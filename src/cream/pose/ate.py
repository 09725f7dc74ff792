"""Absolute Trajectory Error with evo: associate by timestamp, align in closed form (Umeyama), RMSE in metres.

Metric trajectories (RGB-D) are aligned with a rotation and translation (SE(3)); monocular ones also with a
scale (Sim(3)), as is standard, since their scale is unobservable.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cream.data.tum import associate
from cream.errors import CreamError
from cream.pose.trajectory import Trajectory

ALIGNMENTS = ("se3", "sim3")


def require_evo():
    """evo's metrics and trajectory modules, or one line saying how to install them."""
    try:
        from evo.core import metrics, trajectory
    except ImportError:
        raise CreamError(
            "the ATE needs the evo package: pip install -e '.[slam]' (or pip install evo)"
        ) from None
    return metrics, trajectory


@dataclass(kw_only=True)
class AteResult:
    rmse: float
    mean: float
    median: float
    max: float
    pairs: int
    scale: float  # the Sim(3) scale applied to the estimate (1 for SE(3))
    alignment: str
    aligned: Trajectory  # the associated estimate after alignment (for plots)
    reference: Trajectory  # the associated ground truth

    def to_dict(self) -> dict[str, Any]:
        keys = ("rmse", "mean", "median", "max", "pairs", "scale", "alignment")
        return {k: getattr(self, k) for k in keys}


def associated(est: Trajectory, ref: Trajectory, max_dt: float) -> tuple[Trajectory, Trajectory]:
    """The pairs of poses whose timestamps are within max_dt (TUM's greedy nearest pairing)."""
    finite = np.isfinite(ref.poses).all(axis=(1, 2))
    ref = Trajectory(ref.timestamps[finite], ref.poses[finite])
    pairs = associate(est.timestamps, ref.timestamps, max_dt)
    if len(pairs) < 3:
        span = lambda t: f"{t[0]:.3f}..{t[-1]:.3f}" if len(t) else "empty"  # noqa: E731
        raise CreamError(
            f"only {len(pairs)} pose pair(s) associate within {max_dt} s (estimate {span(est.timestamps)}, "
            f"ground truth {span(ref.timestamps)}): check the timestamps or raise max_dt (3 pairs needed)"
        )
    i, j = (np.array(k) for k in zip(*pairs, strict=True))
    return Trajectory(est.timestamps[i], est.poses[i]), Trajectory(ref.timestamps[j], ref.poses[j])


def ate(est: Trajectory, ref: Trajectory, alignment: str = "se3", max_dt: float = 0.02) -> AteResult:
    """ATE of `est` against the ground truth `ref` after the closed-form alignment."""
    if alignment not in ALIGNMENTS:
        raise CreamError(f"unknown alignment '{alignment}' (valid: {', '.join(ALIGNMENTS)})")
    metrics, trajectory = require_evo()
    bad = ~np.isfinite(est.poses).all(axis=(1, 2)) | ~np.isfinite(est.timestamps)
    if bad.any():
        n = int(np.argmax(bad))
        raise CreamError(
            f"the estimated trajectory has {int(bad.sum())} non-finite pose(s) (nan/inf), the first at "
            f"index {n} (t={est.timestamps[n]}): drop or repair those poses before scoring"
        )
    e, r = associated(est, ref, max_dt)
    traj_e = trajectory.PoseTrajectory3D(poses_se3=list(e.poses), timestamps=e.timestamps)
    traj_r = trajectory.PoseTrajectory3D(poses_se3=list(r.poses), timestamps=r.timestamps)
    try:
        _, _, scale = traj_e.align(traj_r, correct_scale=alignment == "sim3")
    except Exception as err:  # evo raises its own GeometryException for degenerate point sets
        raise CreamError(
            f"trajectory alignment failed ({err}): is the estimate degenerate (not moving)?"
        ) from None
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((traj_r, traj_e))
    stats = ape.get_all_statistics()
    aligned = Trajectory(e.timestamps, np.asarray(traj_e.poses_se3))
    return AteResult(
        rmse=float(stats["rmse"]),
        mean=float(stats["mean"]),
        median=float(stats["median"]),
        max=float(stats["max"]),
        pairs=len(e),
        scale=float(scale),
        alignment=alignment,
        aligned=aligned,
        reference=r,
    )


def local_scale(est: Trajectory, ref: Trajectory, window: int = 5) -> np.ndarray:
    """Scale along the trajectory (Fig. 10): estimated / true distance travelled over a sliding window of
    associated frames; 1 everywhere for a drift-free metric trajectory. NaN where the camera barely moves."""
    n = len(est)
    w = max(1, min(window, n - 1))
    d_est = np.linalg.norm(est.positions[w:] - est.positions[:-w], axis=1)
    d_ref = np.linalg.norm(ref.positions[w:] - ref.positions[:-w], axis=1)
    out = np.full(n, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(d_ref > 1e-3, d_est / d_ref, np.nan)
    out[w // 2 : w // 2 + len(ratio)] = ratio
    return out
