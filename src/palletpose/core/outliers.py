"""Stage 5a: statistical outlier removal (as PCL's StatisticalOutlierRemoval).

A voxel is dropped when its mean distance to its ``neighbours`` nearest voxels exceeds the
cluster's mean of that statistic by more than ``std_ratio`` standard deviations: flying pixels
and specks between objects go, surfaces stay.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from palletpose.config import OutlierConfig
from palletpose.core import _kernels as _k

__all__ = ["low_voxels_kept", "statistical_outlier_mask"]


def statistical_outlier_mask(points: NDArray, config: OutlierConfig) -> NDArray[np.bool_]:
    """True for the points to keep."""
    n = len(points)
    k = config.neighbours
    if not config.enabled or n <= k + 1:
        return np.ones(n, dtype=bool)
    if _k.HAVE_NUMBA:
        # The same distances, summed in the same order, without building a tree.
        mean_d = _k.knn_mean_distances(np.ascontiguousarray(points, dtype=np.float64), k)
    else:
        # Build options only change the tree layout, not the (exact) neighbour distances.
        tree = cKDTree(points, balanced_tree=False, compact_nodes=False)
        d, _ = tree.query(points, k=k + 1)
        mean_d = d[:, 1:].mean(axis=1)
    mu, sd = mean_d.mean(), mean_d.std()
    return mean_d <= mu + config.std_ratio * sd


def low_voxels_kept(
    points: NDArray[np.float32],
    references: NDArray[np.float32],
    max_h: float,
    config: OutlierConfig,
) -> NDArray[np.bool_]:
    """True for the voxels at most ``max_h`` above their reference that are no statistical
    outliers among those (the voxels a candidate's face fit uses)."""
    if _k.HAVE_NUMBA and points.dtype == np.float32 and references.dtype == np.float32:
        return _k.sor_keep_low(
            np.ascontiguousarray(points),
            np.ascontiguousarray(references),
            np.float32(max_h),  # compared in float32, as numpy compares a float32 array
            config.neighbours,
            float(config.std_ratio),
            config.enabled,
        )
    low = (points[:, 2] - references) <= max_h
    keep = np.zeros(len(points), dtype=bool)
    if low.sum() > 0:
        keep[low] = statistical_outlier_mask(points[low], config)
    return keep
