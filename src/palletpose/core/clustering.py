"""Stage 4: Euclidean clustering of the band voxels into candidates.

The band is thin (about 0.2 m), so clusters are the connected components of the occupied
cells of a floor grid whose cell is the clustering tolerance (8-connected): two voxels fall
in one cluster when a chain of occupied cells joins them. This is a grid approximation of
Euclidean clustering that costs one labelling of a small 2D image instead of a k-d tree.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from palletpose.config import ClusterConfig
from palletpose.core import _kernels as _k
from palletpose.core.band import VoxelSet
from palletpose.types import Rejection

__all__ = ["Cluster", "cluster_voxels"]

_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass
class Cluster:
    index: int
    voxels: NDArray[np.intp]  # indices into the VoxelSet

    def centroid(self, vox: VoxelSet) -> NDArray[np.float32]:
        return vox.centroid[self.voxels].mean(axis=0)


def _centre(c: NDArray[np.float32]) -> tuple[float, ...]:
    """A rejected cluster's centre (computed only for a rejection)."""
    return tuple(float(x) for x in c.mean(axis=0))


def _grouped(ab: NDArray[np.float32], tolerance: float) -> tuple[NDArray, NDArray, None]:
    """Voxels grouped by connected cell component: (order, bounds) as the compiled
    ``cluster_cells`` gives them (labels in scipy's raster order, groups in voxel order);
    the extents are left to the caller, for the groups that need one."""
    cell = np.floor(ab / np.float32(tolerance)).astype(np.int64)
    # Per column: a reduction along axis 0 of an N×2 array is several times slower.
    ci, cj = cell[:, 0] - cell[:, 0].min(), cell[:, 1] - cell[:, 1].min()
    grid = np.zeros((int(ci.max()) + 1, int(cj.max()) + 1), dtype=bool)
    grid[ci, cj] = True
    labels, n = ndimage.label(grid, structure=_EIGHT)
    lab = labels[ci, cj] - 1
    order = np.argsort(lab, kind="stable")  # numpy radix-sorts the int32 labels: fast
    bounds = np.searchsorted(lab[order], np.arange(n + 1))
    return order, bounds, None


def cluster_voxels(vox: VoxelSet, config: ClusterConfig) -> tuple[list[Cluster], list[Rejection]]:
    """Label connected voxel groups; drop those too small, too large or too narrow."""
    if len(vox.count) == 0:
        return [], []
    extents: NDArray[np.float32] | None
    if _k.HAVE_NUMBA:
        order, bounds, extents = _k.cluster_cells(
            np.ascontiguousarray(vox.centroid[:, :2]), float(config.tolerance_m)
        )
    else:
        order, bounds, extents = _grouped(vox.centroid[:, :2], config.tolerance_m)
    clusters: list[Cluster] = []
    rejected: list[Rejection] = []
    for k, verdict, value, centre in _gated(vox, order, bounds, extents, config):
        if verdict == 0:
            clusters.append(Cluster(k, order[bounds[k] : bounds[k + 1]]))
        elif verdict == 1:
            rejected.append(
                Rejection("cluster", "too many voxels", value, config.max_voxels, k, centre)
            )
        else:
            rejected.append(
                Rejection(
                    "cluster",
                    "narrower than a pallet face",
                    value,
                    config.min_extent_m,
                    k,
                    centre,
                )
            )
    return clusters, rejected


def _gated(
    vox: VoxelSet,
    order: NDArray[np.intp],
    bounds: NDArray[np.intp],
    extents: NDArray[np.float32] | None,
    config: ClusterConfig,
) -> Iterator[tuple[int, int, float, tuple[float, ...] | None]]:
    """The groups of ``min_voxels`` or more, each with its verdict (0 kept, 1 too many voxels,
    2 too narrow), the value judged (voxel count, extent) and, when rejected, its centre."""
    if extents is not None and vox.centroid.dtype == np.float32 and vox.centroid.shape[1] == 3:
        # In one compiled pass: Python objects only for what the caller keeps.
        ks, verdicts, centres = _k.cluster_verdicts(
            order,
            bounds,
            extents,
            np.ascontiguousarray(vox.centroid),
            int(config.min_voxels),
            int(config.max_voxels),
            float(config.min_extent_m),
        )
        for k, verdict, c in zip(ks.tolist(), verdicts.tolist(), centres.tolist(), strict=True):
            if verdict == 0:
                yield k, 0, 0.0, None
            elif verdict == 1:
                yield k, 1, int(bounds[k + 1] - bounds[k]), tuple(c)
            else:
                yield k, 2, float(extents[k]), tuple(c)
        return
    # Specks (most labels) are not worth a diagnostic line each, nor a Python step.
    for k in np.flatnonzero(np.diff(bounds) >= config.min_voxels).tolist():
        members = order[bounds[k] : bounds[k + 1]]
        if len(members) > config.max_voxels:
            yield k, 1, len(members), _centre(vox.centroid[members])
            continue
        if extents is not None:
            extent = float(extents[k])
        else:
            c = vox.centroid[members]
            extent = float(max(np.ptp(c[:, 0]), np.ptp(c[:, 1])))
        if extent < config.min_extent_m:
            yield k, 2, extent, _centre(vox.centroid[members])
            continue
        yield k, 0, 0.0, None
