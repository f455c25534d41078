"""eoshape: inverse design of electro-osmotic actuation of a pre-stretched elastic sheet.

The library (Rust) does the work; this package turns Python arguments into its settings
and its results into numpy arrays and dicts.

Orientation, everywhere an array goes in or out: **row 0 is the y = 0 edge** and column 0
the x = 0 edge (``imshow(a, origin="lower")`` draws it the right way up). Images read from
files are the exception: their first row is the top. Pass ``flip_y=True`` for arrays stored
top row first.

Every solve releases the GIL, so threads design in parallel; designs pickle, so joblib,
multiprocessing, Dask and Ray work unchanged. Refused inputs and failed solves raise
:class:`EoshapeError`, a :class:`ValueError`, with the library's message.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Iterable, Optional, Sequence, Union

import numpy as np

from . import _core
from ._core import EoshapeError

__version__ = _core.__version__
__all__ = [
    "Design",
    "EoshapeError",
    "Forward",
    "Scene",
    "SceneDesign",
    "design",
    "forward",
    "limits",
    "set_limits",
    "sweep",
]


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
    resolution: Union[int, Sequence[int]] = 28,
    lam: float = 0.0,
    time: Optional[float] = None,
    method: str = "spectral",
    modes: Union[str, int] = "auto",
    *,
    tolerance: Optional[float] = None,
    ridge: Optional[float] = None,
    membrane: Sequence[float] = (math.pi, math.pi),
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
    full_qp: bool = False,
    qp_route: Optional[str] = None,
    time_budget: Optional[float] = None,
    fill: Union[None, float, Sequence[float]] = None,
) -> Design:
    """Design patch amplitudes for ``target``.

    ``target``: a 2-D array of the deformation wanted (any sign, row 0 at y = 0), a path
    (an image, ``.npy``, ``.npz[:name]`` or ``.csv``) or ``"bump"`` (the paper's eq. 5.4).
    The other arguments are those of ``eoshape design``: ``lam`` is lambda, ``time`` the
    dimensionless time since switch-on (steady state when None), ``modes`` "auto" or M.
    Hardware limits as in the CLI; ``stuck`` holds (row, col, value) and ``tied`` groups of
    (row, col), rows in the amplitudes.csv layout (row 0 at the top); ``weight`` an array
    (row 0 at y = 0) or a path. With limits, ``full_qp``, ``qp_route`` ("auto", "dense" or
    "splitting") and ``time_budget`` (the splitting route's seconds) choose how the
    constrained QP is solved, as ``--full-qp``, ``--qp-route`` and ``--time-budget``.
    ``fill``: the electrodes' width over their pitch, F or (FX, FY) in (0, 1], as ``--fill``
    (edge to edge when None).
    """
    if tolerance is not None and str(modes) != "auto":
        raise ValueError(
            f"tolerance is the tolerance of modes='auto'; modes={modes!r} would ignore it"
        )
    arr, spec = _split_target(target)
    w_arr, w_spec = (None, None) if weight is None else _split_target(weight)
    inner = _core.design(
        arr,
        spec,
        _resolution(resolution),
        float(lam),
        None if time is None else float(time),
        str(method),
        str(modes),
        1e-6 if tolerance is None else float(tolerance),
        None if ridge is None else float(ridge),
        (float(membrane[0]), float(membrane[1])),
        None if render_points is None else int(render_points),
        bool(invert),
        bool(flip_y),
        amplitude_min,
        amplitude_max,
        neighbour_max,
        bool(neighbour_diagonal),
        budget_l1,
        budget_l2,
        [(int(r), int(c), float(v)) for r, c, v in stuck],
        [[(int(r), int(c)) for r, c in group] for group in tied],
        w_arr,
        w_spec,
        bool(full_qp),
        None if qp_route is None else str(qp_route),
        None if time_budget is None else float(time_budget),
        _fill(fill),
    )
    return Design(inner)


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


def forward(
    amplitudes: Union[np.ndarray, Design, str, "os.PathLike[str]", None] = None,
    *,
    patches: Optional[list] = None,
    lam: Optional[float] = None,
    time: Optional[float] = None,
    modes: Optional[int] = None,
    grid: Optional[int] = None,
    membrane: Optional[Sequence[float]] = None,
) -> Forward:
    """The sheet's deformation and pressure under given patches.

    ``amplitudes``: a 2-D array of a uniform grid's amplitudes (row 0 at y = 0), a
    :class:`Design` or a design's output folder (its lambda, time, membrane, modes and grid
    are used unless given here); or ``patches``, the list of PATCHES.json.
    """
    settings = {"lam": 0.0, "time": None, "modes": None, "grid": 257,
                "membrane": (math.pi, math.pi)}
    if isinstance(amplitudes, Design):
        r = amplitudes.report
        settings.update(lam=r["lambda"], time=r["time"], modes=r["evaluation_modes"],
                        grid=r["render_points"],
                        membrane=(r["membrane"]["length"], r["membrane"]["width"]))
        amplitudes = amplitudes.amplitudes
    elif isinstance(amplitudes, (str, os.PathLike)):
        a, lam0, t0, m0, g0, mem0 = _core.read_design(os.fspath(amplitudes))
        settings.update(lam=lam0, time=t0, modes=m0, grid=g0, membrane=mem0)
        amplitudes = a
    for key, value in (("lam", lam), ("time", time), ("modes", modes), ("grid", grid),
                       ("membrane", membrane)):
        if value is not None:
            settings[key] = value
    arr = None
    if amplitudes is not None:
        arr = np.ascontiguousarray(np.asarray(amplitudes, dtype=np.float64))
        if arr.ndim != 2:
            raise EoshapeError(f"amplitudes must be 2-D (got shape {arr.shape})")
    text = None if patches is None else json.dumps({"patches": list(patches)})
    mem = settings["membrane"]
    d, p, report = _core.forward(
        arr,
        text,
        float(settings["lam"]),
        None if settings["time"] is None else float(settings["time"]),
        None if settings["modes"] is None else int(settings["modes"]),
        int(settings["grid"]),
        (float(mem[0]), float(mem[1])),
    )
    return Forward(d, p, json.loads(report))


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
        full_qp: bool = False,
        *,
        qp_route: Optional[str] = None,
        time_budget: Optional[float] = None,
    ) -> SceneDesign:
        """The bounded design within the hardware's limits. ``qp_route``: "auto", "dense"
        or "splitting" (the routes that may answer, as ``--qp-route``); ``time_budget``: the
        matrix-free routes' wall-clock seconds (``--time-budget``, 600 by default)."""
        return SceneDesign(
            self._inner.design(
                bool(full_qp),
                None if qp_route is None else str(qp_route),
                None if time_budget is None else float(time_budget),
            )
        )

    def __reduce__(self):
        return (_restore_scene, self._inner._state())


def _restore_scene(text: str, origin: str) -> Scene:
    return Scene(_core.Scene.parse(text, origin))


def sweep(
    target: Target,
    resolutions: Union[str, Iterable[int]] = "2..32",
    modes: Union[str, Iterable] = "auto",
    lam: Union[float, Iterable[float]] = 0.0,
    method: Union[str, Iterable[str]] = "spectral",
    time: Optional[float] = None,
    *,
    tolerance: float = 1e-6,
    invert: bool = False,
    flip_y: bool = False,
) -> list:
    """Every combination of resolution, modes, lambda and method; rows as dicts (the
    columns of sweep.csv), ready for ``pandas.DataFrame(rows)``."""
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
