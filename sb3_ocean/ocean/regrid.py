"""Regridding SST fields onto a regular lon/lat grid, and frames onto new times (numpy/scipy only).

The netCDF reader (:mod:`sb3_ocean.ocean.netcdf`) puts every product on the package's regular
:class:`~sb3_ocean.ocean.grid.Grid` with these functions; they work on plain arrays, so any other
source of gridded fields can use them too:

- :func:`native_grid` normalises a source's coordinates (longitudes wrapped around a centre, axes
  sorted, a 2-D pair that is really a product of 1-D axes recognised) into a :class:`NativeGrid`;
- :func:`target_grid` chooses the regular grid (a box and a resolution, or the source's own grid);
- :class:`Regridder` interpolates frames from the source grid onto the target grid: bilinear on a
  rectilinear source, linear on the triangles of the source's own mesh on a curvilinear one (each cell
  of four neighbouring centres split in two), so nothing is invented outside the mesh or across a
  concave coastline or domain corner, as a convex-hull triangulation would;
- :func:`frame_weights` and :func:`lerp` interpolate linearly in time.

Interpolation is conservative about land: a target value is NaN as soon as one source value with a
non-zero weight is NaN, so land (NaN) grows by at most one source cell and never leaks into the sea.
Weights within :data:`SNAP` of 0 or 1 are exactly 0 or 1, so a target node on a source node is a copy,
bit for bit. Degrees throughout; longitudes east, latitudes north.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sb3_ocean.ocean.grid import MAX_GRID_CELLS_ENV, Grid, max_grid_cells

#: ``(lon_min, lon_max, lat_min, lat_max)``, degrees.
Box = tuple[float, float, float, float]

#: Interpolation weights this close to 0 or 1 are exactly 0 or 1 (a node is copied bit for bit).
SNAP = 1e-9
#: Target points located at a time on a curvilinear mesh (bounds the work arrays).
LOCATE_CHUNK = 16384


def wrap_lon(lon: np.ndarray, centre: float) -> np.ndarray:
    """Longitudes into [centre - 180, centre + 180); values already there are kept bit for bit.

    :param lon: longitudes, degrees east, any shape
    :param centre: centre of the target range, degrees east
    :return: wrapped longitudes, ``lon``'s shape
    """
    inside = (lon >= centre - 180) & (lon < centre + 180)
    return np.where(inside, lon, (lon - centre + 180) % 360 - 180 + centre)


@dataclass
class NativeGrid:
    """A source's horizontal grid after longitude normalisation.

    :param curvilinear: True for 2-D lon/lat that are not a product of 1-D axes
    :param lon: longitudes, degrees east: (nx,) sorted ascending, or (ny, nx) for a curvilinear grid
    :param lat: latitudes, degrees north: (ny,) sorted ascending, or (ny, nx)
    :param x_order: rectilinear: source column of each sorted longitude, (nx,); empty if curvilinear
    :param y_order: rectilinear: source row of each sorted latitude, (ny,); empty if curvilinear
    """

    curvilinear: bool
    lon: np.ndarray
    lat: np.ndarray
    x_order: np.ndarray
    y_order: np.ndarray


def native_grid(lon: np.ndarray, lat: np.ndarray, centre: float, label: str, name: str) -> NativeGrid:
    """Normalise a source's coordinates: longitudes around ``centre``, rectilinear axes sorted.

    :param lon: longitudes, degrees east, (nx,) or (ny, nx)
    :param lat: latitudes, degrees north, (ny,) or (ny, nx), the same number of dimensions as ``lon``
    :param centre: longitude the data are wrapped around (the box's centre, or 0), degrees east
    :param label: where the grid comes from, for messages (e.g. ``"truth file 'a.nc'"``)
    :param name: the variable on the grid, for messages
    :return: the :class:`NativeGrid`
    :raises ValueError: naming the axis, for latitudes outside [-90, 90], NaN coordinates
        (rectilinear), fewer than 2 distinct or repeated values, or a longitude seam (data across the
        antimeridian or with a gap)
    """
    with np.errstate(invalid="ignore"):
        outside = np.abs(lat) > 90
    if np.any(outside):
        raise ValueError(
            f"{label}: latitude of {name!r} reaches {lat[outside].flat[0]:g}; allowed: degrees north in "
            "[-90, 90]"
        )
    lon = wrap_lon(lon, centre)
    if lon.ndim == 2:
        # A 2-D lon/lat pair that is really a product of 1-D axes is regridded exactly as one.
        if np.all(lon == lon[:1]) and np.all(lat == lat[:, :1]):
            lon, lat = lon[0], lat[:, 0]
        else:
            return NativeGrid(True, lon, lat, np.empty(0, np.int64), np.empty(0, np.int64))
    for axis, values in (("longitude", lon), ("latitude", lat)):
        if not np.all(np.isfinite(values)):
            raise ValueError(f"{label}: {axis} of {name!r} has NaN or infinite values")
    x_order, y_order = np.argsort(lon, kind="stable"), np.argsort(lat, kind="stable")
    lon, lat = lon[x_order], lat[y_order]
    for axis, values in (("longitude", lon), ("latitude", lat)):
        steps = np.diff(values)
        if values.size < 2 or np.all(steps == 0):
            raise ValueError(f"{label}: {axis} of {name!r} must hold at least 2 distinct values")
        if np.any(steps <= 0):
            k = int(np.flatnonzero(steps <= 0)[0])
            raise ValueError(
                f"{label}: {axis} of {name!r} repeats the value {values[k]:g}; allowed: distinct cell centres"
            )
        # Stretched latitudes are legitimate (Mercator grids); a longitude jump means a seam.
        if axis == "longitude" and steps.max() > 2.5 * np.median(steps):
            k = int(np.argmax(steps))
            raise ValueError(
                f"{label}: {axis} of {name!r} jumps from {values[k]:g} to {values[k + 1]:g}; the "
                "data cross the antimeridian or have a gap: pass a box that lies inside the data on one "
                "side of 180"
            )
    return NativeGrid(False, lon, lat, x_order, y_order)


def native_resolution(native: NativeGrid) -> float:
    """Median spacing of neighbouring source cell centres, degrees.

    :param native: the source grid
    :return: the median distance (in lon/lat degrees) between neighbouring centres
    :raises ValueError: if a curvilinear grid has no two distinct neighbouring centres
    """
    if not native.curvilinear:
        return float(np.median(np.concatenate([np.diff(native.lon), np.diff(native.lat)])))
    steps = np.concatenate(
        [
            np.hypot(np.diff(native.lon, axis=1), np.diff(native.lat, axis=1)).ravel(),
            np.hypot(np.diff(native.lon, axis=0), np.diff(native.lat, axis=0)).ravel(),
        ]
    )
    steps = steps[np.isfinite(steps) & (steps > 0)]
    if steps.size == 0:
        raise ValueError("the curvilinear source grid has no two distinct neighbouring cell centres")
    return float(np.median(steps))


def extent(native: NativeGrid) -> Box:
    """The outermost finite source cell centres, ``(lon_min, lon_max, lat_min, lat_max)``, degrees."""
    lon, lat = native.lon[np.isfinite(native.lon)], native.lat[np.isfinite(native.lat)]
    return (float(lon.min()), float(lon.max()), float(lat.min()), float(lat.max()))


def grid_within(grid: Grid, bounds: Box, step: float) -> bool:
    """Whether every cell centre of ``grid`` lies inside ``bounds`` (no extrapolation needed).

    :param grid: the target grid
    :param bounds: ``(lon_min, lon_max, lat_min, lat_max)`` of the source's cell centres, degrees
    :param step: the grid's cell size, degrees; centres within ``1e-9 * max(1, step)`` of a bound count
        as inside (rounding of the box edges)
    :return: True if the source covers the grid
    """
    lon_min, lon_max, lat_min, lat_max = bounds
    tol = 1e-9 * max(1.0, step)
    return not (
        grid.lon[0] < lon_min - tol
        or grid.lon[-1] > lon_max + tol
        or grid.lat[0] < lat_min - tol
        or grid.lat[-1] > lat_max + tol
    )


def check_grid_cells(n_cells: int, what: str) -> None:
    """Refuse a target grid of more than :func:`~sb3_ocean.ocean.grid.max_grid_cells` cells.

    The generator's limit (:data:`~sb3_ocean.ocean.grid.MAX_GRID_CELLS`, 250,000 cells, or
    ``$SB3_OCEAN_MAX_GRID_CELLS``) applies to the grid a file is read onto too: every frame of truth and
    background is allocated on it, and the env and assimilation work per cell.

    :param n_cells: cells of the grid asked for
    :param what: the grid, for the message (e.g. the box and resolution)
    :raises ValueError: naming the resolution, the count and the limit
    """
    limit = max_grid_cells()
    if n_cells > limit:
        raise ValueError(
            f"resolution: {what} gives {n_cells:,} cells, above the limit of {limit:,}; choose a coarser "
            f"resolution or a smaller box, or raise the limit with the environment variable "
            f"{MAX_GRID_CELLS_ENV}"
        )


def target_grid(
    native: NativeGrid, box: Box | None, resolution: float | None, label: str
) -> tuple[Grid, str]:
    """The regular grid a source is read onto, and a note for the provenance.

    With neither ``box`` nor ``resolution``, an evenly spaced rectilinear source grid is kept as it is;
    otherwise ``Grid.from_box(box, resolution)``, the box defaulting to the source's extent (its cell
    centres) and the resolution to the median source spacing.

    :param native: the source grid
    :param box: ``(lon_min, lon_max, lat_min, lat_max)``, degrees, cell *edges* of the target grid, or None
    :param resolution: target cell size, degrees, or None
    :param label: the source, for messages
    :return: ``(grid, note)``
    :raises ValueError: if the box gives no grid, reaches beyond the source's cell centres, or gives more
        cells than :func:`~sb3_ocean.ocean.grid.max_grid_cells` (checked before anything is allocated)
    """
    if box is None and resolution is None and not native.curvilinear:
        check_grid_cells(native.lon.size * native.lat.size, f"the source grid of {label}")
        try:
            return Grid(lon=native.lon, lat=native.lat), "source grid kept"
        except ValueError:
            pass  # unevenly spaced (HYCOM's Mercator latitudes): regrid at the median spacing below
    step = resolution if resolution is not None else native_resolution(native)
    bounds = box if box is not None else extent(native)
    lon_span, lat_span = bounds[1] - bounds[0], bounds[3] - bounds[2]
    if np.isfinite(step) and step > 0 and np.isfinite(lon_span) and np.isfinite(lat_span):
        cells = max(round(lon_span / step), 0) * max(round(lat_span / step), 0)
        check_grid_cells(cells, f"box {tuple(round(b, 6) for b in bounds)} at resolution {step:g} degrees")
    try:
        grid = Grid.from_box(*bounds, resolution=step)
    except ValueError as exc:
        raise ValueError(f"box {bounds} at resolution {step:g} degrees gives no grid ({exc})") from exc
    lon_min, lon_max, lat_min, lat_max = extent(native)
    if not grid_within(grid, extent(native), step):
        raise ValueError(
            f"box {tuple(round(b, 6) for b in bounds)} lies (partly) outside the data of {label}: at "
            f"resolution {step:g} its cell centres span lon {grid.lon[0]:g}..{grid.lon[-1]:g}, lat "
            f"{grid.lat[0]:g}..{grid.lat[-1]:g}, but the source's cell centres span lon "
            f"{lon_min:g}..{lon_max:g}, "
            f"lat {lat_min:g}..{lat_max:g} (no extrapolation); allowed: a box inside the data"
        )
    kind = "curvilinear, linear on the source mesh triangles" if native.curvilinear else "bilinear"
    return grid, f"regridded ({kind}) to {step:g} deg"


def axis_weights(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left index and weight of the right neighbour of each target in an ascending source axis.

    Targets outside the axis are clamped to its ends (weight 0 or 1).

    :param source: ascending coordinates, (n,), n >= 2
    :param target: coordinates to interpolate to, (m,)
    :return: ``(left, weight)``: index of the left neighbour in [0, n - 2], (m,) int; weight of the right
        neighbour in [0, 1], (m,)
    """
    left = np.clip(np.searchsorted(source, target, side="right") - 1, 0, source.size - 2)
    weight = (target - source[left]) / (source[left + 1] - source[left])
    weight = np.clip(weight, 0.0, 1.0)
    weight[weight < SNAP] = 0.0
    weight[weight > 1 - SNAP] = 1.0
    return left, weight


def lerp(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(1 - w) a + w b where a value with zero weight never contributes (not even its NaN)."""
    return np.where(w == 0, a, np.where(w == 1, b, (1 - w) * a + w * b))


@dataclass(frozen=True)
class FrameWeights:
    """Linear interpolation of frames in time: which source frames to load and how to mix them.

    :param needed: source frame indices to load, ascending, (k,)
    :param first: for each target frame, the position in ``needed`` of its left source frame, (m,)
    :param second: the same for its right source frame, (m,)
    :param weight: weight of the right frame, in [0, 1], (m,); a frame that falls on a source time has
        weight 0 or 1 and its neighbour is not even loaded
    """

    needed: np.ndarray
    first: np.ndarray
    second: np.ndarray
    weight: np.ndarray

    def apply(self, frames: np.ndarray) -> np.ndarray:
        """Target frames from the loaded ``frames[needed]``, shape (k, ...) -> (m, ...)."""
        weight = self.weight.reshape((-1,) + (1,) * (frames.ndim - 1))
        return lerp(frames[self.first], frames[self.second], weight)


def frame_weights(source_h: np.ndarray, target_h: np.ndarray) -> FrameWeights:
    """Weights that interpolate frames at ``source_h`` onto ``target_h`` linearly in time.

    :param source_h: source frame times, hours, strictly increasing, (n,), n >= 2
    :param target_h: target frame times, hours, inside the source's span, (m,)
    :return: the :class:`FrameWeights`
    """
    left, weight = axis_weights(source_h, target_h)
    needed = np.unique(np.concatenate([left[weight < 1], left[weight > 0] + 1]))
    position = {int(k): i for i, k in enumerate(needed)}
    first = np.array(
        [position[int(k)] if w < 1 else position[int(k) + 1] for k, w in zip(left, weight, strict=True)]
    )
    second = np.array(
        [position[int(k) + 1] if w > 0 else position[int(k)] for k, w in zip(left, weight, strict=True)]
    )
    return FrameWeights(needed, first, second, weight)


def cell_corners(values: np.ndarray) -> np.ndarray:
    """The four corners of every cell of a (ny, nx) mesh of centres, shape (4, ny - 1, nx - 1)."""
    ny, nx = values.shape
    return np.stack([values[dj : ny - 1 + dj, di : nx - 1 + di] for dj in (0, 1) for di in (0, 1)])


def locate_in_cells(
    target: np.ndarray, lon: np.ndarray, lat: np.ndarray, cells: np.ndarray, ncol: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The triangle holding each target point among candidate cells, and its barycentric weights.

    :param target: target points (lon, lat), degrees, shape (m, 2)
    :param lon: source cell-centre longitudes of the loaded block, raveled row-major, shape (nrow * ncol,)
    :param lat: the same for latitudes
    :param cells: candidate cells per point as the flat index of their lower-left centre, shape (m, c);
        -1 pads unused slots
    :param ncol: columns of the loaded block
    :return: ``(inside, corner, weight)``: whether a candidate holds the point, shape (m,); the
        triangle's corners as flat indices, shape (m, 3); weights summing to 1 (0 outside), shape (m, 3)
    """
    m = len(target)
    used = cells >= 0
    c00 = np.where(used, cells, 0)
    c01, c10 = c00 + 1, c00 + ncol
    c11 = c10 + 1
    tris = np.concatenate([np.stack([c00, c01, c11], axis=-1), np.stack([c00, c11, c10], axis=-1)], axis=1)
    px, py = lon[tris], lat[tris]  # (m, 2c, 3)
    x, y = target[:, 0, None], target[:, 1, None]
    ax, ay = px[..., 0], py[..., 0]
    ux, uy = px[..., 1] - ax, py[..., 1] - ay
    vx, vy = px[..., 2] - ax, py[..., 2] - ay
    det = ux * vy - vx * uy
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = ((x - ax) * vy - vx * (y - ay)) / det
        l2 = (ux * (y - ay) - (x - ax) * uy) / det
    bary = np.stack([1 - l1 - l2, l1, l2], axis=-1)
    hit = np.concatenate([used, used], axis=1) & (det != 0) & np.all(bary >= -SNAP, axis=-1)
    first = np.argmax(hit, axis=1)
    rows = np.arange(m)
    inside = hit[rows, first]
    weights = bary[rows, first]
    weights[np.abs(weights) < SNAP] = 0.0
    return inside, tris[rows, first], np.where(inside[:, None], weights, 0.0)


class Regridder:
    """Interpolation of one source grid onto the target grid, built once and applied to every frame.

    Only the source rows and columns the interpolation touches are needed: load
    ``frames[:, y_file][:, :, x_file]`` (indices ascending, in the source's own order) and call the
    regridder on that block.

    :param native: the source grid
    :param grid: the target grid
    :param label: the source, for messages
    :raises ValueError: if no cell of a curvilinear source overlaps the target grid
    """

    y_file: np.ndarray  #: source rows to load, ascending
    x_file: np.ndarray  #: source columns to load, ascending

    def __init__(self, native: NativeGrid, grid: Grid, label: str) -> None:
        self.native, self.grid, self.label = native, grid, label
        if native.curvilinear:
            self._build_curvilinear()
        else:
            self._build_rectilinear()

    def _build_rectilinear(self) -> None:
        native, grid = self.native, self.grid
        xl, self.wx = axis_weights(native.lon, grid.lon)
        yl, self.wy = axis_weights(native.lat, grid.lat)
        # Read only the source rows/columns the weights touch, in file order (netCDF reads sorted indices).
        x_sorted = np.unique(np.concatenate([xl, xl + 1]))
        y_sorted = np.unique(np.concatenate([yl, yl + 1]))
        self.x_file = np.sort(native.x_order[x_sorted])
        self.y_file = np.sort(native.y_order[y_sorted])
        # Position of each needed sorted-axis entry inside the loaded (file-ordered) block.
        x_pos = {int(f): i for i, f in enumerate(self.x_file)}
        y_pos = {int(f): i for i, f in enumerate(self.y_file)}
        self.x0 = np.array([x_pos[int(native.x_order[i])] for i in xl])
        self.x1 = np.array([x_pos[int(native.x_order[i + 1])] for i in xl])
        self.y0 = np.array([y_pos[int(native.y_order[j])] for j in yl])
        self.y1 = np.array([y_pos[int(native.y_order[j + 1])] for j in yl])

    def _build_curvilinear(self) -> None:
        native, grid = self.native, self.grid
        # The source mesh itself is triangulated: each cell (quad of neighbouring centres) is split
        # along a diagonal. Interpolation is linear inside a triangle, exact for a field linear in
        # lon/lat, and undefined (NaN) outside the mesh: past its edge, in a concave coastline or a
        # domain corner, where a convex-hull triangulation would invent values.
        corner_lon, corner_lat = cell_corners(native.lon), cell_corners(native.lat)
        corner_finite = np.isfinite(corner_lon) & np.isfinite(corner_lat)
        with np.errstate(invalid="ignore"):
            lon_lo, lon_hi = np.min(corner_lon, axis=0), np.max(corner_lon, axis=0)
            lat_lo, lat_hi = np.min(corner_lat, axis=0), np.max(corner_lat, axis=0)
        # A cell on the longitude seam has corners ~360 degrees apart once wrapped: it is not a cell.
        cell_ok = np.all(corner_finite, axis=0) & (lon_hi - lon_lo < 180.0)
        # Only the cells whose lon/lat bounds meet the target grid are read and searched.
        meets = (
            cell_ok
            & (lon_hi >= grid.lon[0])
            & (lon_lo <= grid.lon[-1])
            & (lat_hi >= grid.lat[0])
            & (lat_lo <= grid.lat[-1])
        )
        if not meets.any():
            raise ValueError(f"{self.label}: no cell of the curvilinear source grid overlaps the box")
        rows, cols = np.flatnonzero(meets.any(axis=1)), np.flatnonzero(meets.any(axis=0))
        self.y_file = np.arange(rows[0], rows[-1] + 2)
        self.x_file = np.arange(cols[0], cols[-1] + 2)
        lon = native.lon[np.ix_(self.y_file, self.x_file)].ravel()
        lat = native.lat[np.ix_(self.y_file, self.x_file)].ravel()
        ncol = self.x_file.size
        cell_ok = cell_ok[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1].ravel()
        tlon, tlat = np.meshgrid(grid.lon, grid.lat)
        target = np.column_stack([tlon.ravel(), tlat.ravel()])
        self.inside = np.zeros(len(target), dtype=bool)
        self.corner = np.zeros((len(target), 3), dtype=np.int64)  # indices into the loaded block's ravel
        self.weights = np.zeros((len(target), 3))
        search = _MeshSearch(lon, lat, cell_ok, ncol)
        # Chunks bound the (points x candidates x 3) work arrays on large target grids.
        for lo in range(0, len(target), LOCATE_CHUNK):
            part = target[lo : lo + LOCATE_CHUNK]
            inside, corner, weights = search.locate(part)
            self.inside[lo : lo + len(part)] = inside
            self.corner[lo : lo + len(part)] = corner
            self.weights[lo : lo + len(part)] = weights

    def __call__(self, block: np.ndarray) -> np.ndarray:
        """Regrid loaded frames (nt, rows, cols) in file order to (nt, ny, nx) on the target grid."""
        nt = block.shape[0]
        ny, nx = self.grid.shape
        if not self.native.curvilinear:
            rows = lerp(block[:, self.y0, :], block[:, self.y1, :], self.wy[None, :, None])
            return lerp(rows[:, :, self.x0], rows[:, :, self.x1], self.wx[None, None, :])
        flat = block.reshape(nt, -1)
        values = flat[:, self.corner]  # (nt, m, 3)
        contributes = self.weights > 0
        poisoned = np.any(np.isnan(values) & contributes[None], axis=2)
        out = np.einsum("tmk,mk->tm", np.where(contributes[None], values, 0.0), self.weights)
        out[:, ~self.inside] = np.nan
        out[poisoned] = np.nan
        return out.reshape(nt, ny, nx)


class _MeshSearch:
    """Finds the mesh triangle holding each target point on a loaded block of a curvilinear grid.

    :param lon: cell-centre longitudes of the block, raveled row-major, (nrow * ncol,)
    :param lat: the same for latitudes
    :param cell_ok: whether each cell (by its lower-left centre, raveled over (nrow - 1, ncol - 1)) is a
        usable quad (finite corners, not across the longitude seam)
    :param ncol: columns of the block
    """

    def __init__(self, lon: np.ndarray, lat: np.ndarray, cell_ok: np.ndarray, ncol: int) -> None:
        self.lon, self.lat, self.ncol = lon, lat, ncol
        self.nrow = lon.size // ncol
        self.vertices = np.flatnonzero(np.isfinite(lon) & np.isfinite(lat))
        self.tree = cKDTree(np.column_stack([lon[self.vertices], lat[self.vertices]]))
        # Cells by the flat index of their lower-left centre in the loaded block; a ball around each
        # usable cell's centroid that reaches its farthest corner is sure to hold any point inside it.
        ok_cells = np.flatnonzero(cell_ok)
        oj, oi = np.divmod(ok_cells, ncol - 1)
        self.ok_flat = oj * ncol + oi
        quad = np.stack([self.ok_flat, self.ok_flat + 1, self.ok_flat + ncol, self.ok_flat + ncol + 1])
        centroid = np.stack([lon[quad].mean(axis=0), lat[quad].mean(axis=0)], axis=1)
        farthest = np.max(np.hypot(lon[quad] - centroid[:, 0], lat[quad] - centroid[:, 1]))
        self.reach = float(farthest) * (1 + 1e-9)
        self.cell_tree = cKDTree(centroid)
        self.usable = np.zeros(self.nrow * ncol, dtype=bool)
        self.usable[self.ok_flat] = True

    def locate(self, part: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`locate_in_cells` for points (m, 2), the candidate cells found by the two trees."""
        nrow, ncol = self.nrow, self.ncol
        # The cell holding a point nearly always has the point's nearest centre as a corner: try
        # the four cells around it first, then, for the points missed (outside the mesh, or
        # strongly sheared cells), every cell whose centroid ball holds the point.
        _, nearest = self.tree.query(part)
        vj, vi = np.divmod(self.vertices[nearest], ncol)
        qj, qi = vj[:, None] + np.array([-1, -1, 0, 0]), vi[:, None] + np.array([-1, 0, -1, 0])
        flat = np.clip(qj, 0, nrow - 1) * ncol + np.clip(qi, 0, ncol - 1)
        in_block = (qj >= 0) & (qj < nrow - 1) & (qi >= 0) & (qi < ncol - 1)
        cells = np.where(in_block & self.usable[flat], flat, -1)
        inside, corner, weights = locate_in_cells(part, self.lon, self.lat, cells, ncol)
        miss = np.flatnonzero(~inside)
        if miss.size:
            balls = self.cell_tree.query_ball_point(part[miss], self.reach)
            width = max(1, max(len(b) for b in balls))
            padded = np.full((miss.size, width), -1, dtype=np.int64)
            for row, ball in enumerate(balls):
                padded[row, : len(ball)] = self.ok_flat[ball]
            inside[miss], corner[miss], weights[miss] = locate_in_cells(
                part[miss], self.lon, self.lat, padded, ncol
            )
        return inside, corner, weights


def regridder_onto(native: NativeGrid, grid: Grid, label: str) -> Regridder:
    """A :class:`Regridder` onto a grid chosen from another source, refused if ``native`` misses part of it.

    :param native: the source grid (e.g. the background's)
    :param grid: the target grid (e.g. chosen from the truth)
    :param label: the source, for messages
    :return: the regridder
    :raises ValueError: if the source's cell centres do not cover every target cell centre
    """
    if not grid_within(grid, extent(native), grid.dlon):
        lon_min, lon_max, lat_min, lat_max = extent(native)
        raise ValueError(
            f"{label} does not cover the truth's grid (cell centres lon {grid.lon[0]:g}..{grid.lon[-1]:g}, "
            f"lat {grid.lat[0]:g}..{grid.lat[-1]:g}); its cell centres span lon {lon_min:g}..{lon_max:g}, "
            f"lat {lat_min:g}..{lat_max:g}; allowed: a background that covers the box"
        )
    return Regridder(native, grid, label)
