"""The navigation driver's global planner: the free space of a world as a grid graph with a
cost that keeps to the middle of passages (as a costmap's inflation does), its shortest paths
(Dijkstra), and their smoothing."""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from odom_laser_calib.sim import world as world_mod

#: The planner's grid [m]; its paths keep this much more than the required clearance [m].
GRID_RESOLUTION_M = 0.1
PLAN_MARGIN_M = 0.1
#: Path cost per metre: 1 + WALL_COST · exp(−(clearance − the least allowed) / WALL_COST_DECAY_M).
WALL_COST = 3.0
WALL_COST_DECAY_M = 0.3
#: Moving average of a planned path over this length [m].
PATH_SMOOTHING_M = 1.0

class Roadmap:
    """The free space of a world as an 8-connected grid graph; shortest paths on it.

    A cell is free when its centre is at least ``min_clearance_m`` from every wall; an edge
    costs its length times ``1 + WALL_COST · exp(−(clearance − min_clearance_m) / WALL_COST_DECAY_M)``
    with the smaller clearance of its two cells.
    """

    def __init__(self, world: NDArray[np.float64], min_clearance_m: float) -> None:
        x0, x1 = world[:, 0::2].min(), world[:, 0::2].max()
        y0, y1 = world[:, 1::2].min(), world[:, 1::2].max()
        nx = int(math.ceil((x1 - x0) / GRID_RESOLUTION_M))
        ny = int(math.ceil((y1 - y0) / GRID_RESOLUTION_M))
        ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing='ij')
        centres = np.column_stack([x0 + (ix.ravel() + 0.5) * GRID_RESOLUTION_M,
                                   y0 + (iy.ravel() + 0.5) * GRID_RESOLUTION_M])
        clearance = np.concatenate([world_mod.clearance(world, centres[i:i + 1024])
                                    for i in range(0, centres.shape[0], 1024)])
        free = (clearance >= min_clearance_m).reshape(nx, ny)
        node_of = np.full((nx, ny), -1)
        node_of[free] = np.arange(int(free.sum()))
        #: Free cell centres (N, 2) [m] and their clearance (N,) [m].
        self.xy_m = centres[free.ravel()]
        self.clearance_m = clearance[free.ravel()]
        rows, cols, costs = [], [], []
        for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
            a = node_of[max(0, -dx):nx - max(0, dx), max(0, -dy):ny - max(0, dy)]
            b = node_of[max(0, dx):nx + min(0, dx), max(0, dy):ny + min(0, dy)]
            both = (a >= 0) & (b >= 0)
            a, b = a[both], b[both]
            worst = np.minimum(self.clearance_m[a], self.clearance_m[b]) - min_clearance_m
            rows.append(a)
            cols.append(b)
            costs.append(math.hypot(dx, dy) * GRID_RESOLUTION_M
                         * (1.0 + WALL_COST * np.exp(-worst / WALL_COST_DECAY_M)))
        n = self.xy_m.shape[0]
        self._graph = coo_matrix((np.concatenate(costs), (np.concatenate(rows), np.concatenate(cols))),
                                 shape=(n, n)).tocsr()

    def nearest_node(self, xy_m: tuple[float, float]) -> int:
        return int(np.argmin(np.hypot(self.xy_m[:, 0] - xy_m[0], self.xy_m[:, 1] - xy_m[1])))

    def shortest_paths(self, source: int) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
        """Cost to every node (inf if unreachable) and each node's predecessor."""
        return dijkstra(self._graph, directed=False, indices=source, return_predecessors=True)

    def path(self, predecessors: NDArray[np.int32], target: int) -> NDArray[np.float64]:
        """The node positions (K, 2) from the source to ``target``."""
        nodes = [target]
        while predecessors[nodes[-1]] >= 0:
            nodes.append(int(predecessors[nodes[-1]]))
        return self.xy_m[nodes[::-1]]


def smooth_path(points_xy_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Moving average over PATH_SMOOTHING_M (the ends kept), resampled every GRID_RESOLUTION_M."""
    half = int(round(0.5 * PATH_SMOOTHING_M / GRID_RESOLUTION_M))
    if points_xy_m.shape[0] > 2 and half > 0:
        padded = np.vstack([np.repeat(points_xy_m[:1], half, 0), points_xy_m,
                            np.repeat(points_xy_m[-1:], half, 0)])
        kernel = np.full(2 * half + 1, 1.0 / (2 * half + 1))
        smoothed = np.column_stack([np.convolve(padded[:, k], kernel, mode='valid') for k in (0, 1)])
        smoothed[[0, -1]] = points_xy_m[[0, -1]]
        points_xy_m = smoothed
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points_xy_m, axis=0).T))])
    samples = np.linspace(0.0, arc[-1], max(2, int(math.ceil(arc[-1] / GRID_RESOLUTION_M)) + 1))
    return np.column_stack([np.interp(samples, arc, points_xy_m[:, k]) for k in (0, 1)])
