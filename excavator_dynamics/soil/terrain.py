"""The terrain: a height field z = h(x, y) the cutting edge cuts and the bucket dumps onto (Oxyz, m).

The compiled helpers take the terrain's geometry as ``geo = [x0, y0, resolution, ...]``; node (i, j) is the
surface height at (x0 + i r, y0 + j r). No ROS import.
"""

from __future__ import annotations

import math

import numpy as np

from ..conventions import AnyArray, FloatArray
from ..dynamics.jit import njit


@njit(cache=True)
def _height(grid: FloatArray, geo: FloatArray, x: float, y: float) -> float:
    """Bilinear surface height at (x, y); -inf off the grid (no soil there)."""
    fx = (x - geo[0]) / geo[2]
    fy = (y - geo[1]) / geo[2]
    nx = grid.shape[0]
    ny = grid.shape[1]
    if fx < 0.0 or fy < 0.0 or fx > nx - 1 or fy > ny - 1:
        return -np.inf
    ix = min(int(fx), nx - 2)
    iy = min(int(fy), ny - 2)
    sx = fx - ix
    sy = fy - iy
    # an array element: Any to numpy's stubs
    return (grid[ix, iy] * (1.0 - sx) + grid[ix + 1, iy] * sx) * (1.0 - sy) + (  # type: ignore[no-any-return]
        grid[ix, iy + 1] * (1.0 - sx) + grid[ix + 1, iy + 1] * sx
    ) * sy



@njit(cache=True)
def _cut_kernel(p: FloatArray, R: FloatArray, grid: FloatArray, geo: FloatArray, width: float,
                max_volume: float) -> float:
    """Lower the surface under the cutting edge to the edge's height; returns the volume cut (m³).

    The edge (width ``width`` along ξ4, centre K) sweeps a band one cell long along the horizontal
    normal to the edge (half-open intervals: an edge of width w covers w / r nodes on average).
    If the volume to remove exceeds ``max_volume`` (what still fits in the bucket), every
    cell's cut is scaled down by the same factor.
    """
    ex = R[0, 0]
    ey = R[1, 0]
    ez = R[2, 0]
    eh = math.sqrt(ex * ex + ey * ey)
    if eh < 1e-6 or max_volume <= 0.0:
        return 0.0
    ux = ex / eh  # horizontal unit vector along the edge
    uy = ey / eh
    slope = ez / eh  # dz of the edge per horizontal metre along it
    half_lat = 0.5 * width * eh
    r = geo[2]
    half_lon = 0.5 * r
    x0 = geo[0]
    y0 = geo[1]
    nx = grid.shape[0]
    ny = grid.shape[1]
    ext_x = abs(ux) * half_lat + abs(uy) * half_lon  # bounding box of the rotated band
    ext_y = abs(uy) * half_lat + abs(ux) * half_lon
    i0 = max(int(math.floor((p[0] - ext_x - x0) / r)), 0)
    i1 = min(int(math.ceil((p[0] + ext_x - x0) / r)), nx - 1)
    j0 = max(int(math.floor((p[1] - ext_y - y0) / r)), 0)
    j1 = min(int(math.ceil((p[1] + ext_y - y0) / r)), ny - 1)
    total = 0.0
    for sweep in range(2):
        if sweep == 1:
            if total <= 0.0:
                return 0.0
            scale = min(1.0, max_volume / (total * r * r))
        for i in range(i0, i1 + 1):
            dx = x0 + i * r - p[0]
            for j in range(j0, j1 + 1):
                dy = y0 + j * r - p[1]
                s = dx * ux + dy * uy
                lon = -dx * uy + dy * ux
                # half-open intervals: an edge of width w covers w / r nodes on average
                if -half_lat <= s < half_lat and -half_lon <= lon < half_lon:
                    zb = p[2] + s * slope
                    dh = grid[i, j] - zb
                    if dh > 0.0:
                        if sweep == 0:
                            total += dh
                        else:
                            grid[i, j] -= dh * scale
    return total * r * r * scale  # type: ignore[no-any-return]  # an array element: Any to numpy's stubs


@njit(cache=True)
def _deposit_kernel(grid: FloatArray, geo: FloatArray, x: float, y: float, radius: float, volume: float) -> float:
    """Spread ``volume`` (m³) evenly over the nodes within ``radius`` of (x, y).

    Returns the volume that landed (0 if the disc misses the grid).
    """
    r = geo[2]
    x0 = geo[0]
    y0 = geo[1]
    nx = grid.shape[0]
    ny = grid.shape[1]
    rad = max(radius, 0.75 * r)  # > r/√2: the disc always holds the nearest node
    i0 = max(int(math.floor((x - rad - x0) / r)), 0)
    i1 = min(int(math.ceil((x + rad - x0) / r)), nx - 1)
    j0 = max(int(math.floor((y - rad - y0) / r)), 0)
    j1 = min(int(math.ceil((y + rad - y0) / r)), ny - 1)
    n = 0
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            ddx = x0 + i * r - x
            ddy = y0 + j * r - y
            if ddx * ddx + ddy * ddy <= rad * rad:
                n += 1
    if n == 0:
        return 0.0
    dh = volume / (n * r * r)
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            ddx = x0 + i * r - x
            ddy = y0 + j * r - y
            if ddx * ddx + ddy * ddy <= rad * rad:
                grid[i, j] += dh
    return volume



class Terrain:
    """A height field z = h(x, y) over a rectangle of the ground, in Oxyz (m).

    Nodes sit at x = x_min + i r, y = y_min + j r (r the resolution); each node stands for one r × r
    cell, so the soil volume above a datum is Σ (h − datum) r². Off the grid there is no soil
    (:meth:`height_at` returns -inf).
    """

    def __init__(
        self,
        *,
        x_min_m: float = -10.0,
        x_max_m: float = 10.0,
        y_min_m: float = -10.0,
        y_max_m: float = 10.0,
        resolution_m: float = 0.05,
        height_m: float = 0.0,
    ) -> None:
        """Args:
            x_min_m, x_max_m, y_min_m, y_max_m: extent of the working area (m, Oxyz).
            resolution_m: node spacing (m).
            height_m: height of the flat initial surface in the world frame (m).

        Raises:
            ValueError: on an empty extent or a non-positive resolution.
        """
        if not resolution_m > 0.0:
            raise ValueError(f'resolution_m: must be > 0, got {resolution_m}')
        if not (x_max_m > x_min_m and y_max_m > y_min_m):
            raise ValueError('extent: need x_max_m > x_min_m and y_max_m > y_min_m')
        nx = int(round((x_max_m - x_min_m) / resolution_m)) + 1
        ny = int(round((y_max_m - y_min_m) / resolution_m)) + 1
        if nx < 2 or ny < 2:
            raise ValueError('extent: must span at least two nodes in x and y')
        self.resolution_m = float(resolution_m)
        self.base_height_m = float(height_m)
        self.heights = np.full((nx, ny), float(height_m))  # heights[i, j] at (x_m[i], y_m[j])
        self.x_m = x_min_m + resolution_m * np.arange(nx)
        self.y_m = y_min_m + resolution_m * np.arange(ny)
        self._geo = np.array([x_min_m, y_min_m, resolution_m, nx, ny], dtype=float)

    @property
    def cell_area_m2(self) -> float:
        return self.resolution_m * self.resolution_m

    def height_at(self, x_m: float, y_m: float) -> float:
        """Bilinear surface height at (x, y) (m); -inf off the grid."""
        return float(_height(self.heights, self._geo, float(x_m), float(y_m)))

    def volume_m3(self) -> float:
        """Soil volume above the initial flat surface, Σ (h − base) r² (m³; negative once dug)."""
        return float((self.heights - self.base_height_m).sum() * self.cell_area_m2)

    def cut(
        self,
        edge_centre_m: FloatArray,
        bucket_rotation: FloatArray,
        width_m: float,
        *,
        max_volume_m3: float = math.inf,
    ) -> float:
        """Cut the surface down to the cutting edge (centre K, along the bucket's ξ4 axis).

        Returns:
            The volume removed (m³), at most ``max_volume_m3``.
        """
        return float(
            _cut_kernel(
                np.ascontiguousarray(edge_centre_m, dtype=float),
                np.ascontiguousarray(bucket_rotation, dtype=float),
                self.heights,
                self._geo,
                float(width_m),
                float(max_volume_m3),
            )
        )

    def deposit(self, x_m: float, y_m: float, volume_m3: float, *, radius_m: float = 0.5) -> float:
        """Spread a volume of soil evenly over a disc under (x, y).

        Returns:
            The volume that landed on the grid (m³): all of it, or 0 when the disc misses the grid.
        """
        return float(
            _deposit_kernel(
                self.heights, self._geo, float(x_m), float(y_m), float(radius_m), float(volume_m3)
            )
        )

    def points(self, *, stride: int = 1) -> AnyArray:
        """The surface as an (N, 3) float32 array of nodes [x, y, z] (m, Oxyz), every ``stride``-th.

        For recording and for the node's terrain PointCloud2 (convert to REP 103 there).
        """
        if stride < 1:
            raise ValueError(f'stride: must be >= 1, got {stride}')
        xs, ys = self.x_m[::stride], self.y_m[::stride]
        h = self.heights[::stride, ::stride]
        out = np.empty((xs.size, ys.size, 3), dtype=np.float32)
        out[..., 0] = xs[:, None]
        out[..., 1] = ys[None, :]
        out[..., 2] = h
        return out.reshape(-1, 3)

    def reset(self) -> None:
        """Back to the flat initial surface."""
        self.heights[:] = self.base_height_m
