"""eoshape: inverse design of electro-osmotic actuation of a pre-stretched elastic sheet.

The library (Rust) does the work; this package turns Python arguments into its settings
and its results into numpy arrays and dicts.

Orientation, everywhere an array goes in or out: **row 0 is the y = 0 edge** and column 0
the x = 0 edge (``imshow(a, origin="lower")`` draws it the right way up). Images read from
files are the exception: their first row is the top. Pass ``flip_y=True`` for arrays stored
top row first.

Every solve releases the GIL, so threads design in parallel; designs pickle, so joblib,
multiprocessing, Dask and Ray work unchanged. Refused inputs and failed solves raise
:class:`EoshapeError`, a :class:`ValueError`, with the library's message; what a run
noticed (its report's ``warnings``) is issued through :func:`warnings.warn` as
:class:`EoshapeWarning`. Every argument after the first is keyword-only, and is mapped to
the library's settings by the same specification layer the command line uses, so both
refuse the same requests in the same words.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from typing import Any, Iterable, Optional, Sequence, Union

import numpy as np

from . import _core
from ._core import EoshapeError

__version__ = _core.__version__
__all__ = [
    "Axisym",
    "Design",
    "EoshapeError",
    "EoshapeWarning",
    "Forward",
    "ForwardSeries",
    "Scene",
    "SceneDesign",
    "SequenceDesign",
    "axisym",
    "design",
    "design_sequence",
    "forward",
    "forward_operator",
    "limits",
    "set_limits",
    "stability",
    "sweep",
]


class EoshapeWarning(UserWarning):
    """What a run noticed and wrote into its report's ``warnings`` (a fallback, lost
    accuracy, a linear model past its validity, ...): the result is still returned."""


def _warn(report: dict) -> dict:
    for w in report.get("warnings", ()):
        warnings.warn(w, EoshapeWarning, stacklevel=3)
    return report


def set_limits(
    memory_bytes: Optional[float] = None, seconds: Optional[float] = None
) -> None:
    """Refuse, before they start, requests estimated to need more than `memory_bytes`
    of memory or `seconds` of time on this machine (the CLI's `--memory-limit` and
    `--time-limit`). `None` leaves memory to what the machine has and time unlimited."""
    _core.set_limits(memory_bytes, seconds)


def limits() -> dict:
    """The limits set by :func:`set_limits`: `{"memory_bytes": ..., "seconds": ...}`."""
    m, s = _core.limits()
    return {"memory_bytes": m, "seconds": s}

Target = Union[np.ndarray, str, "os.PathLike[str]"]


def _split_target(target: Any) -> tuple:
    """(array, spec): a 2-D float array, or a path / 'bump'."""
    if isinstance(target, (str, os.PathLike)):
        return None, os.fspath(target)
    a = np.asarray(target, dtype=np.float64)
    if a.ndim != 2:
        raise EoshapeError(
            f"a target array must be 2-D (got {a.ndim}-D, shape {a.shape})"
        )
    return np.ascontiguousarray(a), None


def _resolution(resolution: Union[int, Sequence[int]]) -> tuple:
    if isinstance(resolution, (int, np.integer)):
        return int(resolution), int(resolution)
    nx, ny = resolution
    return int(nx), int(ny)


class _Solved:
    """What a design and a scene design share: report, deformation, pickling."""

    __slots__ = ("_inner", "_report")

    def __init__(self, inner: "_core.Solved"):
        self._inner = inner
        self._report = None

    @property
    def report(self) -> dict:
        """The keys of report.json."""
        if self._report is None:
            self._report = json.loads(self._inner.report_json)
        return self._report

    @property
    def rel_l2_error(self) -> float:
        return self.report["rel_l2_error"]

    def deformation(self, grid: Optional[int] = None) -> np.ndarray:
        """The deformation on grid x grid nodes (the design's render grid by default), row 0
        at y = 0 (metres for a scene design)."""
        return self._inner.deformation(grid)

    def __reduce__(self):
        return (_restore, (type(self), self._inner._state()))


def _restore(cls, state):
    return cls(_core.Solved._from_state(state))


class Design(_Solved):
    """A finished design: ``amplitudes`` (shape (D_y, D_x), row 0 at y = 0), ``report``,
    ``rel_l2_error`` and ``deformation(grid)``."""

    __slots__ = ()

    @property
    def amplitudes(self) -> np.ndarray:
        return self._inner.values

    def __repr__(self) -> str:
        r = self.report
        return (
            f"<eoshape.Design D={r['resolution']} M={r['modes']} "
            f"rel_l2_error={self.rel_l2_error:.4e}>"
        )


def design(
    target: Target,
    *,
    resolution: Union[int, Sequence[int]] = 28,
    lam: float = 0.0,
    time: Optional[float] = None,
    method: Optional[str] = None,
    modes: Union[str, int] = "auto",
    tolerance: Optional[float] = None,
    ridge: Optional[float] = None,
    membrane: Optional[Sequence[float]] = None,
    render_points: Optional[int] = None,
    invert: bool = False,
    flip_y: bool = False,
    amplitude_min: Optional[float] = None,
    amplitude_max: Optional[float] = None,
    neighbour_max: Optional[float] = None,
    neighbour_diagonal: bool = False,
    budget_l1: Optional[float] = None,
    budget_l2: Optional[float] = None,
    stuck: Iterable[Sequence] = (),
    tied: Iterable[Iterable[Sequence[int]]] = (),
    weight: Optional[Target] = None,
    weight_outside: Optional[float] = None,
    full_qp: bool = False,
    qp_route: Optional[str] = None,
    time_budget: Optional[float] = None,
    fill: Union[None, float, Sequence[float]] = None,
) -> Design:
    """Design patch amplitudes for a target (``eoshape design TARGET``).

    Parameters
    ----------
    target : array_like or str or os.PathLike
        The deformation wanted: a 2-D array (any sign, row 0 at y = 0), a path (an image,
        ``.npy``, ``.npz[:name]`` or ``.csv``) or ``"bump"`` (the paper's eq. 5.4).
    resolution : int or (int, int)
        D, or (D_x, D_y).
    lam : float
        lambda, the bending-to-tension ratio.
    time : float, optional
        Dimensionless time since switch-on; the steady state when None.
    method : str, optional
        ``spectral`` (default), ``normal``, ``eig-threshold``, ``gauge``, ``orthogonal`` or
        ``tikhonov``.
    modes : "auto" or int
        Modes per direction, or ``"auto"`` to converge them to ``tolerance``.
    tolerance : float, optional
        The relative tolerance of ``modes="auto"`` (1e-6); refused with a count.
    ridge : float, optional
        The ridge weight of ``method="tikhonov"`` (from the L-curve when None).
    membrane : (float, float), optional
        The membrane's sides (pi x pi).
    render_points : int, optional
        Nodes per side of the rendered deformation.
    invert, flip_y : bool
        Read an image's luminance as the target; read an array top row first.
    amplitude_min, amplitude_max, neighbour_max, budget_l1, budget_l2 : float, optional
        The hardware's limits, as ``--amplitude-min`` ... ``--budget-l2``.
    neighbour_diagonal : bool
        The neighbour limit binds diagonal pairs too.
    stuck : iterable of (row, col, value)
        Patches stuck at a value (rows in the amplitudes.csv layout, row 0 at the top).
    tied : iterable of groups of (row, col)
        Patches wired together.
    weight : array_like or str, optional
        Where the error counts: an array (row 0 at y = 0) or a path.
    weight_outside : float, optional
        The weight where ``weight`` is zero (a scalar weight outside a mask).
    full_qp, qp_route, time_budget
        How a constrained design's QP is solved: the whole QP to clarabel; the routes
        that may answer (``"auto"``, ``"dense"``, ``"splitting"``); the matrix-free routes'
        seconds. Refused without limits.
    fill : float or (float, float), optional
        The electrodes' width over their pitch, in (0, 1] (edge to edge when None).

    Returns
    -------
    Design
        The amplitudes, the report (the keys of report.json) and the deformation. The
        report's warnings are issued as :class:`EoshapeWarning`.
    """
    arr, spec = _split_target(target)
    w_arr, w_spec = (None, None) if weight is None else _split_target(weight)
    request = {
        **_grid_request(resolution, fill, modes, tolerance, lam, membrane, render_points),
        "time": None if time is None else float(time),
        "method": None if method is None else str(method),
        "ridge": None if ridge is None else float(ridge),
        "full_qp": bool(full_qp),
        "qp_route": None if qp_route is None else str(qp_route),
        "time_budget": None if time_budget is None else float(time_budget),
        "constraints": {
            "amplitude_min": amplitude_min,
            "amplitude_max": amplitude_max,
            "neighbour_max": neighbour_max,
            "neighbour_diagonal": bool(neighbour_diagonal),
            "budget_l1": budget_l1,
            "budget_l2": budget_l2,
            "stuck": [[int(r), int(c), float(v)] for r, c, v in stuck],
            "tied": [[[int(r), int(c)] for r, c in group] for group in tied],
        },
        "weight_outside": None if weight_outside is None else float(weight_outside),
    }
    inner = _core.design(
        arr, spec, w_arr, w_spec, json.dumps(request), bool(invert), bool(flip_y)
    )
    d = Design(inner)
    _warn(d.report)
    return d


def _grid_request(resolution, fill, modes, tolerance, lam, membrane, render_points) -> dict:
    """The keys a design and a design in time share (the library's spec)."""
    return {
        "resolution": list(_resolution(resolution)),
        "fill": _fill_spec(fill),
        "modes": modes if isinstance(modes, str) else int(modes),
        "tolerance": None if tolerance is None else float(tolerance),
        "lambda": float(lam),
        "membrane": _membrane_spec(membrane),
        "render": None if render_points is None else int(render_points),
    }


def _fill_spec(fill):
    f = _fill(fill)
    return None if f is None else {"x": f[0], "y": f[1]}


def _membrane_spec(membrane):
    if membrane is None:
        return None
    return {"length": float(membrane[0]), "width": float(membrane[1])}


class SequenceDesign:
    """A design in time: ``drive`` (shape (K, D_y, D_x), row 0 at y = 0: each patch's
    value from one breakpoint ``times[k]`` to the next), ``times``, ``frames`` (the
    achieved deformation at each frame, on the render grid) and ``report``."""

    __slots__ = ("drive", "times", "frames", "report")

    def __init__(self, drive, times, frames, report):
        self.drive = drive
        self.times = times
        self.frames = frames
        self.report = report

    @property
    def rel_l2_error(self) -> float:
        return self.report["rel_l2_error"]

    def __reduce__(self):
        return (SequenceDesign, (self.drive, self.times, self.frames, self.report))

    def __repr__(self) -> str:
        return (
            f"<eoshape.SequenceDesign K={len(self.times)} "
            f"rel_l2_error={self.rel_l2_error:.4e}>"
        )


def design_sequence(
    frames: Union[Target, Sequence[Target]],
    *,
    frame_times: Optional[Sequence[float]] = None,
    frame_interval: Optional[float] = None,
    frame_count: Optional[int] = None,
    frame_weights: Optional[Sequence[float]] = None,
    periodic: bool = False,
    velocity: Optional[Sequence[float]] = None,
    resolution: Union[int, Sequence[int]] = 28,
    lam: float = 0.0,
    modes: Union[str, int] = "auto",
    tolerance: Optional[float] = None,
    membrane: Optional[Sequence[float]] = None,
    render_points: Optional[int] = None,
    fill: Union[None, float, Sequence[float]] = None,
    invert: bool = False,
    flip_y: bool = False,
) -> SequenceDesign:
    """The drive of a sequence of shapes (``eoshape design --frames`` / ``--velocity``).

    Parameters
    ----------
    frames : target or sequence of targets
        One target per frame (arrays or paths, as :func:`design` takes them), or with
        ``velocity`` the one target that moves.
    frame_times : sequence of float, optional
        The frames' times, increasing and positive (dimensionless).
    frame_interval : float, optional
        Frames at dt, 2 dt, ... instead of ``frame_times``.
    frame_count : int, optional
        The number of frames of a moving target.
    frame_weights : sequence of float, optional
        One weight per frame.
    periodic : bool
        The drive repeats with the period of the last frame time.
    velocity : (float, float), optional
        The target moves at (vx, vy), membrane units per unit time.
    resolution, lam, modes, tolerance, membrane, render_points, fill, invert, flip_y
        As for :func:`design`.

    Returns
    -------
    SequenceDesign
        The drive, its breakpoints, the achieved frames and the report; the report's
        warnings are issued as :class:`EoshapeWarning`.
    """
    if isinstance(frames, (str, os.PathLike, np.ndarray)):
        frames = [frames]
    arrays, specs = [], []
    for f in frames:
        a, sp = _split_target(f)
        if a is not None:
            arrays.append(a)
        else:
            specs.append(sp)
    if arrays and specs:
        raise EoshapeError("give the frames as arrays or as paths, not both")
    request = {
        **_grid_request(resolution, fill, modes, tolerance, lam, membrane, render_points),
        "frame_times": None if frame_times is None else [float(t) for t in frame_times],
        "frame_interval": None if frame_interval is None else float(frame_interval),
        "frame_count": None if frame_count is None else int(frame_count),
        "frame_weights": None
        if frame_weights is None
        else [float(w) for w in frame_weights],
        "periodic": bool(periodic),
        "velocity": None if velocity is None else [float(v) for v in velocity],
    }
    values, times, (nx, ny), rendered, report = _core.design_sequence(
        arrays, specs, json.dumps(request), bool(invert), bool(flip_y)
    )
    # the library's patch order: row-major, row 0 at y = 0 (as amplitudes)
    drive = np.asarray(values).reshape(len(times), ny, nx)
    out = SequenceDesign(drive, list(times), list(rendered), json.loads(report))
    _warn(out.report)
    return out


def _fill(fill):
    if fill is None:
        return None
    if isinstance(fill, (int, float)):
        return (float(fill), float(fill))
    fx, fy = fill
    return (float(fx), float(fy))


class Forward:
    """A forward run: ``deformation`` and ``pressure`` on the grid (row 0 at y = 0) and
    ``report`` (the keys of forward's report.json)."""

    __slots__ = ("deformation", "pressure", "report")

    def __init__(self, deformation: np.ndarray, pressure: np.ndarray, report: dict):
        self.deformation = deformation
        self.pressure = pressure
        self.report = report

    def __reduce__(self):
        return (Forward, (self.deformation, self.pressure, self.report))

    def __repr__(self) -> str:
        r = self.report
        return f"<eoshape.Forward d in [{r['deformation_min']:.4e}, {r['deformation_max']:.4e}]>"


class ForwardSeries:
    """A forward run at many times (``eoshape forward --times``): ``frames`` (the
    deformation at each time on the grid, row 0 at y = 0), ``times`` and ``report`` (its
    ``rows`` hold the extremes at each time, the columns of timeseries.csv)."""

    __slots__ = ("frames", "times", "report")

    def __init__(self, frames: list, times: list, report: dict):
        self.frames = frames
        self.times = times
        self.report = report

    def __reduce__(self):
        return (ForwardSeries, (self.frames, self.times, self.report))

    def __repr__(self) -> str:
        return f"<eoshape.ForwardSeries {len(self.times)} times>"


def _forward_settings(amplitudes, lam, time, modes, grid, membrane):
    """(amplitudes, settings): a Design's or a design folder's settings, each overridden
    by a keyword given."""
    settings = {"lam": 0.0, "time": None, "modes": None, "grid": 257,
                "membrane": (math.pi, math.pi), "fill": None}
    if isinstance(amplitudes, Design):
        r = amplitudes.report
        settings.update(lam=r["lambda"], time=r["time"], modes=r["evaluation_modes"],
                        grid=r["render_points"],
                        membrane=(r["membrane"]["length"], r["membrane"]["width"]))
        if "fill" in r:
            settings["fill"] = (r["fill"]["x"], r["fill"]["y"])
        amplitudes = amplitudes.amplitudes
    elif isinstance(amplitudes, (str, os.PathLike)):
        a, lam0, t0, m0, g0, mem0 = _core.read_design(os.fspath(amplitudes))
        settings.update(lam=lam0, time=t0, modes=m0, grid=g0, membrane=mem0)
        amplitudes = a
    for key, value in (("lam", lam), ("time", time), ("grid", grid),
                       ("membrane", membrane)):
        if value is not None:
            settings[key] = value
    if modes is not None:
        settings["modes"] = None if modes == "auto" else int(modes)
    return amplitudes, settings


def forward(
    amplitudes: Union[np.ndarray, Design, str, "os.PathLike[str]", None] = None,
    *,
    drive: Optional[tuple] = None,
    patches: Optional[list] = None,
    lam: Optional[float] = None,
    time: Optional[float] = None,
    times: Optional[Sequence[float]] = None,
    modes: Union[None, str, int] = None,
    grid: Optional[int] = None,
    membrane: Optional[Sequence[float]] = None,
    fill: Union[None, float, Sequence[float]] = None,
) -> Union[Forward, ForwardSeries]:
    """The sheet's deformation and pressure under given patches (``eoshape forward``).

    Parameters
    ----------
    amplitudes : array_like or Design or str, optional
        A uniform grid's amplitudes (2-D, row 0 at y = 0), a :class:`Design` or a
        design's output folder (its lambda, time, membrane, modes and grid are used
        unless given here).
    drive : (times, values), optional
        A grid drive instead: breakpoint times and values of shape (K, D_y, D_x), each
        row held from its time to the next (as drive.csv, or a :class:`SequenceDesign`'s
        ``(times, drive)``).
    patches : list, optional
        The list of PATCHES.json instead.
    lam : float, optional
        lambda (0).
    time : float, optional
        Dimensionless time since switch-on (the steady state when None).
    times : sequence of float, optional
        Output times instead of ``time``: a :class:`ForwardSeries` comes back.
    modes : int or "auto", optional
        Modes per direction (``"auto"``: grid - 1).
    grid : int, optional
        Nodes per side (257).
    membrane : (float, float), optional
        The membrane's sides (pi x pi).
    fill : float or (float, float), optional
        The grid's electrode width over pitch.

    Returns
    -------
    Forward or ForwardSeries
    """
    amplitudes, settings = _forward_settings(amplitudes, lam, time, modes, grid, membrane)
    arr = None
    if amplitudes is not None:
        arr = np.ascontiguousarray(np.asarray(amplitudes, dtype=np.float64))
        if arr.ndim != 2:
            raise EoshapeError(f"amplitudes must be 2-D (got shape {arr.shape})")
    drv = None
    if drive is not None:
        t, v = drive
        v = np.asarray(v, dtype=np.float64)
        if v.ndim != 3:
            raise EoshapeError(f"a drive's values must be (K, D_y, D_x) (got shape {v.shape})")
        k, ny, nx = v.shape
        drv = ([float(x) for x in t], np.ascontiguousarray(v.reshape(k, ny * nx)), (nx, ny))
    text = None if patches is None else json.dumps({"patches": list(patches)})
    mem = settings["membrane"]
    f = _fill(fill) if fill is not None else settings["fill"]
    common = dict(
        modes=None if settings["modes"] is None else int(settings["modes"]),
        grid=int(settings["grid"]),
        membrane=(float(mem[0]), float(mem[1])),
    )
    if times is not None:
        if time is not None:
            raise EoshapeError("give time or times, not both")
        frames, report = _core.forward_series(
            arr, drv, text, f, float(settings["lam"]), [float(t) for t in times],
            common["modes"], common["grid"], common["membrane"],
        )
        return ForwardSeries(list(frames), [float(t) for t in times], json.loads(report))
    d, p, report = _core.forward(
        arr,
        drv,
        text,
        f,
        float(settings["lam"]),
        None if settings["time"] is None else float(settings["time"]),
        common["modes"],
        common["grid"],
        common["membrane"],
    )
    return Forward(d, p, json.loads(report))


def forward_operator(
    resolution: Union[int, Sequence[int], Design],
    *,
    lam: Optional[float] = None,
    time: Optional[float] = None,
    modes: Union[None, str, int] = None,
    grid: Optional[int] = None,
    membrane: Optional[Sequence[float]] = None,
    fill: Union[None, float, Sequence[float]] = None,
):
    """The forward map as a :class:`scipy.sparse.linalg.LinearOperator`: amplitudes,
    flattened from (D_y, D_x) with row 0 at y = 0, to the deformation on grid x grid
    nodes, flattened the same way; ``rmatvec`` is its adjoint. Separable and matrix-free
    (no dense matrix is formed), for a user's own solver or controller.

    Parameters
    ----------
    resolution : int or (int, int) or Design
        D or (D_x, D_y); or a :class:`Design`, whose grid and settings are taken (each
        overridden by a keyword given).
    lam, time, modes, grid, membrane, fill
        As for :func:`forward`.

    Returns
    -------
    scipy.sparse.linalg.LinearOperator
        Of shape (grid**2, D_x * D_y).
    """
    try:
        from scipy.sparse.linalg import LinearOperator
    except ImportError as e:  # pragma: no cover - scipy is optional
        raise ImportError("forward_operator needs scipy (pip install scipy)") from e
    if isinstance(resolution, Design):
        r = resolution.report
        nx, ny = resolution.amplitudes.shape[1], resolution.amplitudes.shape[0]
        _, settings = _forward_settings(resolution, lam, time, modes, grid, membrane)
    else:
        nx, ny = _resolution(resolution)
        _, settings = _forward_settings(None, lam, time, modes, grid, membrane)
    mem = settings["membrane"]
    f = _fill(fill) if fill is not None else settings["fill"]
    inner = _core.ForwardMap(
        (nx, ny),
        f,
        float(settings["lam"]),
        None if settings["time"] is None else float(settings["time"]),
        None if settings["modes"] is None else int(settings["modes"]),
        int(settings["grid"]),
        (float(mem[0]), float(mem[1])),
    )

    def matvec(a):
        return inner.apply(np.ascontiguousarray(a, dtype=np.float64).ravel())

    def rmatvec(g):
        return inner.adjoint(np.ascontiguousarray(g, dtype=np.float64).ravel())

    return LinearOperator(inner.shape, matvec=matvec, rmatvec=rmatvec, dtype=np.float64)


class SceneDesign(_Solved):
    """A bounded design of a device, in SI units: ``per_patch`` (V/m or V, shape
    (D_y, D_x), row 0 at y = 0), ``report`` and ``deformation(grid)`` in metres."""

    __slots__ = ()

    @property
    def per_patch(self) -> np.ndarray:
        return self._inner.values


class Scene:
    """A physical device (the TOML scene of ``eoshape design --scene``)."""

    __slots__ = ("_inner",)

    def __init__(self, inner: "_core.Scene"):
        self._inner = inner

    @classmethod
    def from_toml(cls, path: Union[str, "os.PathLike[str]"]) -> "Scene":
        return cls(_core.Scene.from_toml(os.fspath(path)))

    def design(
        self,
        *,
        full_qp: bool = False,
        qp_route: Optional[str] = None,
        time_budget: Optional[float] = None,
    ) -> SceneDesign:
        """The bounded design within the hardware's limits (``eoshape design --scene``).

        Parameters
        ----------
        full_qp : bool
            Hand clarabel the whole QP (``--full-qp``).
        qp_route : str, optional
            ``"auto"``, ``"dense"`` or ``"splitting"``: the routes that may answer
            (``--qp-route``).
        time_budget : float, optional
            The matrix-free routes' wall-clock seconds (``--time-budget``, 600).

        Returns
        -------
        SceneDesign
            The per-patch fields or zeta potentials in SI, the report and the
            deformation in metres; the report's warnings are issued as
            :class:`EoshapeWarning`.
        """
        d = SceneDesign(
            self._inner.design(
                bool(full_qp),
                None if qp_route is None else str(qp_route),
                None if time_budget is None else float(time_budget),
            )
        )
        _warn(d.report)
        return d

    def __reduce__(self):
        return (_restore_scene, self._inner._state())


def _restore_scene(text: str, origin: str) -> Scene:
    return Scene(_core.Scene.parse(text, origin))


def sweep(
    target: Target,
    *,
    resolutions: Union[str, Iterable[int]] = "2..32",
    modes: Union[str, Iterable] = "auto",
    lam: Union[float, Iterable[float]] = 0.0,
    method: Union[str, Iterable[str]] = "spectral",
    time: Optional[float] = None,
    tolerance: float = 1e-6,
    invert: bool = False,
    flip_y: bool = False,
) -> list:
    """Every combination of resolution, modes, lambda and method (``eoshape sweep``).

    Parameters
    ----------
    target : array_like or str
        As for :func:`design`.
    resolutions : str or iterable of int
        ``"4,6,8"``, ``"2..32"``, ``"2..32:2"`` or a list.
    modes : "auto" or int or iterable
        Mode settings to try (``"auto"`` converges to ``tolerance``).
    lam, method : float or str, or iterables of them
        The lambdas and methods to try.
    time : float, optional
        Dimensionless time (the steady state when None).

    Returns
    -------
    list of dict
        The rows (the columns of sweep.csv), ready for ``pandas.DataFrame(rows)``.
    """
    if isinstance(resolutions, str):
        resolutions = _core.parse_resolutions(resolutions)
    modes = [modes] if isinstance(modes, (str, int)) else list(modes)
    lams = [lam] if isinstance(lam, (int, float)) else list(lam)
    methods = [method] if isinstance(method, str) else list(method)
    arr, spec = _split_target(target)
    rows = _core.sweep(
        arr,
        spec,
        [int(d) for d in resolutions],
        [str(m) for m in modes],
        [float(x) for x in lams],
        [str(m) for m in methods],
        None if time is None else float(time),
        float(tolerance),
        bool(invert),
        bool(flip_y),
    )
    return json.loads(rows)


def stability(
    target: Target = "bump",
    *,
    resolutions: Union[str, Iterable[int]] = "4..48:4",
    lam: Union[float, Iterable[float]] = (0.0, 1e-3, 1.0, 10.0),
    method: Union[str, Iterable[str]] = (
        "spectral", "normal", "eig-threshold", "gauge", "orthogonal", "tikhonov"
    ),
    invert: bool = False,
    flip_y: bool = False,
) -> list:
    """Every method against every (D, lambda) (``eoshape stability``): where each breaks
    down, loses rank or falls behind the best.

    Parameters
    ----------
    target : array_like or str
        As for :func:`design` (the bump by default).
    resolutions : str or iterable of int
        As for :func:`sweep`.
    lam, method : float or str, or iterables of them
        The lambdas and methods.

    Returns
    -------
    list of dict
        The rows (the columns of stability.csv).
    """
    if isinstance(resolutions, str):
        resolutions = _core.parse_resolutions(resolutions)
    lams = [lam] if isinstance(lam, (int, float)) else list(lam)
    methods = [method] if isinstance(method, str) else list(method)
    arr, spec = _split_target(target)
    rows = _core.stability(
        arr,
        spec,
        [int(d) for d in resolutions],
        [float(x) for x in lams],
        [str(m) for m in methods],
        bool(invert),
        bool(flip_y),
    )
    return json.loads(rows)


class Axisym:
    """The nonlinear axisymmetric membrane (§6): ``profiles`` (a dict of arrays ``r``,
    ``d``, ``h``, ``tension``, ``p`` and, for the Bessel actuation, ``d0``), ``history``
    (``(t, d_max)`` at every accepted step of a transient) and ``report``."""

    __slots__ = ("profiles", "history", "report")

    def __init__(self, profiles: dict, history: list, report: dict):
        self.profiles = profiles
        self.history = history
        self.report = report

    def __reduce__(self):
        return (Axisym, (self.profiles, self.history, self.report))

    def __repr__(self) -> str:
        return f"<eoshape.Axisym d_max={self.report['d_max']:.6e}>"


def axisym(
    *,
    alpha: Optional[float] = None,
    beta: Optional[float] = None,
    vr: Optional[float] = None,
    slip: Optional[tuple] = None,
    nu: Optional[float] = None,
    radius: Optional[float] = None,
    time: Optional[float] = None,
    tolerance: Optional[float] = None,
) -> Axisym:
    """The nonlinear axisymmetric membrane of §6 at finite alpha and beta
    (``eoshape axisym``): the steady state, or the transient from rest to ``time``.

    Parameters
    ----------
    alpha : float, optional
        T_in / T, the tension the deflection induces over the pre-tension (0).
    beta : float, optional
        d* / h0, the deflection over the film thickness (0).
    vr : float, optional
        V_r of the Bessel actuation f_F = V_r J1(chi1 r / R_m) (eq. 6.11; -2 when neither
        this nor ``slip`` is given).
    slip : (r, f), optional
        A slip profile instead: radii from 0 to ``radius`` and the slip at each.
    nu : float, optional
        Poisson's ratio (0.5).
    radius : float, optional
        R_m, the membrane's radius (2).
    time : float, optional
        Time since switch-on (the steady state when None).
    tolerance : float, optional
        Relative change of d_max and T_max under grid refinement to stop at (1e-10).
    Absent keywords take the library's defaults, as the CLI's absent flags do.

    Returns
    -------
    Axisym
        The profiles, the history and the report; the report's warnings are issued as
        :class:`EoshapeWarning`.
    """
    def num(v):
        return None if v is None else float(v)

    request = {
        "alpha": num(alpha),
        "beta": num(beta),
        "vr": num(vr),
        "slip": None if slip is None else [[float(x) for x in slip[0]],
                                           [float(x) for x in slip[1]]],
        "nu": num(nu),
        "radius": num(radius),
        "time": num(time),
        "tolerance": num(tolerance),
    }
    profiles, history, report = _core.axisym(json.dumps(request))
    out = Axisym(
        {name: np.asarray(v) for name, v in profiles},
        [tuple(h) for h in history],
        json.loads(report),
    )
    _warn(out.report)
    return out
