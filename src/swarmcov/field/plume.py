"""A gas plume: sources released into the wind, solved on the world's grid
(``[field] kind = "plume"``).

The concentration ``c(x, t)`` (mass per unit area) obeys the advection-diffusion equation

    dc/dt + div(u c) = D lap(c) - k c + s(x, t)

with wind ``u``, diffusivity ``D``, decay rate ``k`` and sources ``s``. :class:`PlumeSolver`
solves it by finite volumes on the cells of the world's grid:

- **Faces.** A face between two free cells is open; a face next to an obstacle cell is closed
  (no flux of any kind: gas goes round buildings and through doors). A face on the domain's
  edge is open (``boundary = "open"``: outflow, with clean air beyond the edge: no advective
  inflow, and diffusion toward a concentration of 0 one cell out) or closed
  (``boundary = "closed"``).
- **Fluxes.** Through an open face, the advective flux is first-order upwind
  (``u_n h c_upwind``) and the diffusive flux ``D (c_a - c_b)``. Each face's flux leaves one
  cell and enters the other, so mass is conserved to round-off; with every face closed at the
  edges and no decay, the total mass is the mass released.
- **Time.** Explicit Euler steps of ``dt <= 0.95 / max_cell(sum_out u_n / h + n_open D / h^2)``:
  every cell's new value is then a non-negative combination of the old values (the upwind
  scheme's CFL limit and the explicit diffusion limit together), so concentrations stay
  ``>= 0`` and nothing oscillates. Decay is applied exactly per step (``exp(-k dt)``); a
  source releases ``rate`` times the overlap of the step with ``[start, stop)``, into the cell
  that holds it.
- **Wind.** ``flow = "uniform"``: the wind on every open face. ``flow = "potential"`` (default):
  the wind made divergence-free around the obstacles, ``u = U + grad(phi)`` with
  ``lap(phi) = -div(U)`` on the free cells, no flow through closed faces and ``phi = 0``
  beyond open edges (one sparse solve per axis at construction; a wind varying in time is the
  same combination of the two unit flows). Wind then streams through doors and around
  buildings instead of piling into walls.

The scheme is first order in space and time: its error (mostly the upwind scheme's numerical
diffusion, ``|u| h / 2``) falls linearly with the spacing.

:class:`PlumeField` steps the solver in frames of ``frame_s`` seconds. A frame's wind is
constant: the configured ``wind``, or with ``wind_direction_sd`` / ``wind_speed_sd`` > 0 a
seeded Ornstein-Uhlenbeck process of correlation time ``wind_time_s`` around it, drawn frame by
frame from ``wind_seed``. ``field(points, t)`` is the concentration in the cell holding each
point, linear in time between two frames; ``t`` may go back (the field then starts again from
``t = 0``), so the field is a function of ``t`` alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field
from scipy import ndimage, sparse
from scipy.sparse.linalg import spsolve

from ..config.rules import NonNegativeFloat, Point2, PositiveFloat, Rule, choice, integer

__all__ = [
    "CFL_SAFETY",
    "PlumeField",
    "PlumeParams",
    "PlumeSolver",
    "Source",
    "WindProcess",
    "plume_field",
]

CFL_SAFETY = 0.95
"""Fraction of the positivity limit that a solver step takes."""


# ------------------------------------------------------------------------------ params
def _seconds(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError("not a number")
    return value


Stop = Annotated[
    float,
    BeforeValidator(_seconds),
    Field(gt=0),
    Rule("a time > 0 in seconds, or inf (never)"),
]


class Source(BaseModel):
    """A release: ``position`` ``[x, y]`` (in a free cell), ``rate`` (mass per second), from
    ``start`` until ``stop`` (seconds; ``inf``, the default: for ever)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    position: Point2
    rate: PositiveFloat
    start: NonNegativeFloat = 0.0
    stop: Stop = math.inf


class PlumeParams(BaseModel):
    """The keys of ``[field] kind = "plume"`` (see the module docstring): ``sources``,
    ``wind`` ``[u, v]`` (m/s), ``diffusivity`` (m^2/s), ``decay`` (1/s), ``flow``
    (``"potential"`` or ``"uniform"``), ``boundary`` (``"open"`` or ``"closed"``),
    ``frame_s``, and the wind's variation ``wind_direction_sd`` (degrees), ``wind_speed_sd``
    (m/s), ``wind_time_s`` (s) and ``wind_seed``."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    sources: tuple[Source, ...] = ()
    wind: Point2 = (0.0, 0.0)
    diffusivity: PositiveFloat = 0.1
    decay: NonNegativeFloat = 0.0
    flow: choice("potential", "uniform") = "potential"  # type: ignore[valid-type]
    boundary: choice("open", "closed") = "open"  # type: ignore[valid-type]
    frame_s: PositiveFloat = 1.0
    wind_direction_sd: NonNegativeFloat = 0.0
    wind_speed_sd: NonNegativeFloat = 0.0
    wind_time_s: PositiveFloat = 60.0
    wind_seed: integer(0) = Field(default=0)  # type: ignore[valid-type]


# ------------------------------------------------------------------------------ solver
class PlumeSolver:
    """Finite-volume advection-diffusion on the cells ``free (ny, nx)`` of side ``spacing``
    (see the module docstring). Concentrations are ``(ny, nx)`` arrays, 0 on obstacle cells;
    faces are ``(ny, nx + 1)`` (x faces, face ``i`` west of cell ``i``) and ``(ny + 1, nx)``
    (y faces)."""

    def __init__(
        self,
        free: np.ndarray,
        spacing: float,
        diffusivity: float,
        *,
        decay: float = 0.0,
        boundary: str = "open",
        flow: str = "potential",
    ) -> None:
        free = np.asarray(free, dtype=bool)
        if free.ndim != 2 or free.size == 0:
            raise ValueError(f"free: must be a non-empty (ny, nx) mask, got shape {free.shape}")
        for name, v in (("spacing", spacing), ("diffusivity", diffusivity)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be finite and > 0, got {v!r}")
        if not (math.isfinite(decay) and decay >= 0):
            raise ValueError(f"decay: must be finite and >= 0, got {decay!r}")
        if boundary not in ("open", "closed"):
            raise ValueError(f"boundary: must be 'open' or 'closed', got {boundary!r}")
        if flow not in ("potential", "uniform"):
            raise ValueError(f"flow: must be 'potential' or 'uniform', got {flow!r}")
        self.free = free
        self.h = float(spacing)
        self.diffusivity = float(diffusivity)
        self.decay = float(decay)
        self.boundary = boundary
        self.flow = flow
        edge = boundary == "open"
        pad = np.pad(free, 1, constant_values=False)
        # a face is open between two free cells, or on the edge next to a free cell (open edges)
        ox = pad[1:-1, :-1] & pad[1:-1, 1:]
        oy = pad[:-1, 1:-1] & pad[1:, 1:-1]
        if edge:
            ox[:, 0], ox[:, -1] = free[:, 0], free[:, -1]
            oy[0, :], oy[-1, :] = free[0, :], free[-1, :]
        self.open_x, self.open_y = ox, oy
        self.open_count = (
            ox[:, :-1].astype(int) + ox[:, 1:] + oy[:-1, :] + oy[1:, :]
        )  # open faces per cell
        self._unit: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None
        self._unit = None

    # ---------------------------------------------------------------- wind on the faces
    def face_velocities(self, wind: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """The normal velocities ``(ux (ny, nx + 1), uy (ny + 1, nx))`` of ``wind`` ``(u, v)``
        on the faces (0 on closed faces)."""
        u, v = float(wind[0]), float(wind[1])
        if self.flow == "uniform":
            return u * self.open_x, v * self.open_y
        (ax, ay), (bx, by) = self._unit_flows()
        return u * ax + v * bx, u * ay + v * by

    def _unit_flows(self) -> Any:
        if self._unit is None:
            self._unit = (self._potential(1.0, 0.0), self._potential(0.0, 1.0))
        return self._unit

    def _potential(self, u: float, v: float) -> tuple[np.ndarray, np.ndarray]:
        """The flow ``(u, v) + grad(phi)`` on the open faces with zero divergence in every free
        cell: ``A phi = -h div``, ``A`` the graph Laplacian of the open faces (``phi = 0`` one
        cell beyond an open edge); a component of free cells reached by no open edge has its
        ``phi`` fixed at one cell (its equations are then consistent and one is redundant)."""
        free, h = self.free, self.h
        ny, nx = free.shape
        ox, oy = self.open_x, self.open_y
        bx, by = u * ox, v * oy
        div = bx[:, 1:] - bx[:, :-1] + by[1:, :] - by[:-1, :]  # outflow per cell (velocity)
        index = np.full(free.shape, -1, dtype=np.intp)
        cells = np.flatnonzero(free.ravel())
        index.ravel()[cells] = np.arange(len(cells))
        rows: list[np.ndarray] = []
        cols: list[np.ndarray] = []
        vals: list[np.ndarray] = []
        # interior open faces: x faces 1..nx-1 between (j, i-1) and (j, i); y faces likewise
        for a, b in (
            (index[:, :-1][ox[:, 1:-1]], index[:, 1:][ox[:, 1:-1]]),
            (index[:-1, :][oy[1:-1, :]], index[1:, :][oy[1:-1, :]]),
        ):
            one = np.ones(len(a))
            rows += [a, b, a, b]
            cols += [b, a, a, b]
            vals += [one, one, -one, -one]
        # open edge faces: phi = 0 beyond
        edge = np.zeros(free.shape)
        edge[:, 0] += ox[:, 0]
        edge[:, -1] += ox[:, -1]
        edge[0, :] += oy[0, :]
        edge[-1, :] += oy[-1, :]
        rows.append(index[free])
        cols.append(index[free])
        vals.append(-edge[free])
        n = len(cells)
        a_mat = sparse.coo_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        ).tocsr()
        rhs = -h * div[free]
        labels, count = ndimage.label(free)  # 4-connected: cells that share a face
        reached = np.zeros(count + 1, dtype=bool)
        reached[np.unique(labels[edge > 0])] = True
        pinned = [
            int(index.ravel()[np.flatnonzero(labels.ravel() == lab)[0]])
            for lab in range(1, count + 1)
            if not reached[lab]
        ]
        if pinned:
            keep = np.ones(n)
            keep[pinned] = 0.0
            a_mat = sparse.diags(keep) @ a_mat + sparse.diags(1.0 - keep)
            rhs[pinned] = 0.0
        phi_cells = spsolve(a_mat.tocsc(), rhs) if n else np.zeros(0)
        phi = np.zeros((ny, nx))
        phi[free] = phi_cells
        pp = np.pad(phi, ((0, 0), (1, 1)))
        ux = bx + (pp[:, 1:] - pp[:, :-1]) / h * ox
        pp = np.pad(phi, ((1, 1), (0, 0)))
        uy = by + (pp[1:, :] - pp[:-1, :]) / h * oy
        return np.where(ox, ux, 0.0), np.where(oy, uy, 0.0)

    # ---------------------------------------------------------------- stepping
    def max_step(self, ux: np.ndarray, uy: np.ndarray) -> float:
        """The largest step that keeps every new value a non-negative combination of the old
        (the CFL and diffusion limits together); ``inf`` when nothing moves."""
        out = (
            np.maximum(ux[:, 1:], 0.0)
            + np.maximum(-ux[:, :-1], 0.0)
            + np.maximum(uy[1:, :], 0.0)
            + np.maximum(-uy[:-1, :], 0.0)
        ) / self.h + self.open_count * (self.diffusivity / (self.h * self.h))
        rate = float(out[self.free].max()) if self.free.any() else 0.0
        return math.inf if rate <= 0 else 1.0 / rate

    def step(self, c: np.ndarray, ux: np.ndarray, uy: np.ndarray, dt: float) -> np.ndarray:
        """One explicit step of ``dt`` (at most :meth:`max_step`): the new ``(ny, nx)``."""
        d, h = self.diffusivity, self.h
        cx = np.pad(c, ((0, 0), (1, 1)))
        west, east = cx[:, :-1], cx[:, 1:]
        fx = np.where(ux > 0, ux * west, ux * east) * h + d * (west - east)
        fx *= self.open_x
        cy = np.pad(c, ((1, 1), (0, 0)))
        south, north = cy[:-1, :], cy[1:, :]
        fy = np.where(uy > 0, uy * south, uy * north) * h + d * (south - north)
        fy *= self.open_y
        out = fx[:, 1:] - fx[:, :-1] + fy[1:, :] - fy[:-1, :]  # mass per second leaving
        new = c - (dt / (h * h)) * out
        if self.decay > 0:
            new *= math.exp(-self.decay * dt)
        return np.where(self.free, new, 0.0)

    def advance(
        self,
        c: np.ndarray,
        wind: tuple[float, float],
        t0: float,
        duration: float,
        sources: tuple[tuple[int, int, float, float, float], ...] = (),
    ) -> np.ndarray:
        """``c`` at ``t0`` advanced by ``duration`` seconds under a constant ``wind``, in equal
        steps within :data:`CFL_SAFETY` of :meth:`max_step`; ``sources`` are ``(j, i, rate,
        start, stop)`` (``stop`` may be ``inf``), each step's release added before the step."""
        ux, uy = self.face_velocities(wind)
        limit = CFL_SAFETY * self.max_step(ux, uy)
        n = 1 if math.isinf(limit) else max(1, math.ceil(duration / limit))
        dt = duration / n
        area = self.h * self.h
        for k in range(n):
            a = t0 + k * dt
            b = t0 + (k + 1) * dt if k + 1 < n else t0 + duration
            if sources:
                c = c.copy()
                for j, i, rate, start, stop in sources:
                    overlap = min(b, stop) - max(a, start)
                    if overlap > 0:
                        c[j, i] += rate * overlap / area
            c = self.step(c, ux, uy, b - a)
        return c


# ------------------------------------------------------------------------------ wind
class WindProcess:
    """The wind of each frame ``k`` (time ``k * frame_s``): ``wind`` turned by an
    Ornstein-Uhlenbeck angle (s.d. ``direction_sd`` degrees) and changed in speed by another
    (s.d. ``speed_sd`` m/s, speed floored at 0), both of correlation time ``time_s`` and 0 at
    frame 0, drawn in order from ``numpy.random.default_rng(seed)`` (two normals a frame)."""

    def __init__(
        self,
        wind: tuple[float, ...],
        frame_s: float,
        *,
        direction_sd: float = 0.0,
        speed_sd: float = 0.0,
        time_s: float = 60.0,
        seed: int = 0,
    ) -> None:
        self.wind = (float(wind[0]), float(wind[1]))
        self.speed = math.hypot(*self.wind)
        self.angle = math.atan2(self.wind[1], self.wind[0])
        self.direction_sd = math.radians(direction_sd)
        self.speed_sd = float(speed_sd)
        self.a = math.exp(-frame_s / time_s)
        self.varying = direction_sd > 0 or speed_sd > 0
        self._rng = np.random.default_rng(seed)
        self._states = [(0.0, 0.0)]

    def __call__(self, k: int) -> tuple[float, float]:
        """The wind ``(u, v)`` of frame ``k >= 0``."""
        if not self.varying:
            return self.wind
        a, root = self.a, math.sqrt(1.0 - self.a * self.a)
        while len(self._states) <= k:
            x, y = self._states[-1]
            e = self._rng.standard_normal(2)
            self._states.append(
                (a * x + root * self.direction_sd * e[0], a * y + root * self.speed_sd * e[1])
            )
        x, y = self._states[k]
        speed = max(0.0, self.speed + y)
        return (speed * math.cos(self.angle + x), speed * math.sin(self.angle + x))


# ------------------------------------------------------------------------------ field
@dataclass(eq=False)
class PlumeField:
    """The plume on ``world``'s grid: ``field(points (q, 2), t) -> (q,)`` (see the module
    docstring); :meth:`grid` gives the whole ``(ny, nx)`` concentration at ``t``."""

    solver: PlumeSolver
    origin: tuple[float, float]
    sources: tuple[tuple[int, int, float, float, float], ...]
    wind: WindProcess
    frame_s: float = 1.0

    time_varying: ClassVar[bool] = True
    Params: ClassVar[type] = PlumeParams

    @classmethod
    def from_config(cls, config: Any, world: Any) -> PlumeField:
        """The registry's factory (``field.kind = "plume"``): :func:`plume_field`."""
        return plume_field(config, world)

    def __post_init__(self) -> None:
        self._restart()

    def _restart(self) -> None:
        zero = np.zeros(self.solver.free.shape)
        self._k = 0  # frames _k and _k + 1 are held
        self._frames = (zero, self._next(zero, 0))

    def _next(self, c: np.ndarray, k: int) -> np.ndarray:
        f = self.frame_s
        return self.solver.advance(c, self.wind(k), k * f, f, self.sources)

    def released_by(self, t: float) -> float:
        """Mass the sources release over ``[0, t]``."""
        return float(
            sum(rate * max(0.0, min(t, stop) - start) for _, _, rate, start, stop in self.sources)
        )

    def grid(self, t: float) -> np.ndarray:
        """The concentration ``(ny, nx)`` at time ``t >= 0`` (a new array)."""
        t = float(t)
        if not (math.isfinite(t) and t >= 0):
            raise ValueError(f"t: must be finite and >= 0, got {t!r}")
        f = self.frame_s
        k = int(t // f)
        if k < self._k:
            self._restart()
        while self._k < k:  # frames are replaced, never changed in place
            self._frames = (self._frames[1], self._next(self._frames[1], self._k + 1))
            self._k += 1
        a = t / f - k
        c0, c1 = self._frames
        if a <= 0.0:
            return c0.copy()
        return (1.0 - a) * c0 + a * c1

    def __call__(self, points: np.ndarray, t: float = 0.0) -> np.ndarray:
        """The concentration in the cell holding each of ``points (q, 2)`` at time ``t``; 0
        outside the grid and in obstacle cells."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        c = self.grid(t)
        ny, nx = c.shape
        h = self.solver.h
        i = np.floor((pts[:, 0] - self.origin[0]) / h)
        j = np.floor((pts[:, 1] - self.origin[1]) / h)
        inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        out = np.zeros(len(pts))
        out[inside] = c[j[inside].astype(np.intp), i[inside].astype(np.intp)]
        return out


def plume_field(config: Any, world: Any) -> PlumeField:
    """``[field] kind = "plume"``: :class:`PlumeField` on ``world``'s grid and free cells. A
    configuration without ``sources`` (one written for another kind) gives a plume without
    sources (0 everywhere)."""
    from ..errors import ConfigError

    p = PlumeParams(**dict(config.field.params)) if config.field.kind == "plume" else PlumeParams()
    solver = PlumeSolver(
        world.free,
        world.spacing,
        p.diffusivity,
        decay=p.decay,
        boundary=p.boundary,
        flow=p.flow,
    )
    x0, y0 = world.domain[0], world.domain[2]
    sources = []
    for k, s in enumerate(p.sources):
        x, y = s.position
        i = math.floor((x - x0) / world.spacing)
        j = math.floor((y - y0) / world.spacing)
        if not (0 <= i < world.nx and 0 <= j < world.ny):
            raise ConfigError(
                f"field.sources[{k}].position: must lie in the domain {list(world.domain)}, "
                f"got [{x!r}, {y!r}]"
            )
        if not world.free[j, i]:
            raise ConfigError(
                f"field.sources[{k}].position: lies in an obstacle cell, got [{x!r}, {y!r}]"
            )
        stop = float(s.stop)
        if stop <= s.start:
            raise ConfigError(
                f"field.sources[{k}].stop: must be > start ({s.start!r}), got {s.stop!r}"
            )
        sources.append((j, i, float(s.rate), float(s.start), stop))
    wind = WindProcess(
        p.wind,
        p.frame_s,
        direction_sd=p.wind_direction_sd,
        speed_sd=p.wind_speed_sd,
        time_s=p.wind_time_s,
        seed=p.wind_seed,
    )
    return PlumeField(solver, (x0, y0), tuple(sources), wind, p.frame_s)
