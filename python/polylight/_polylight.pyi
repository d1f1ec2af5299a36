"""Type stubs of the native module ``polylight._polylight`` (crates/polylight-py).

Array arguments accept anything ``numpy.asarray`` turns into floats; results
are new numpy arrays.
"""

import os
import pathlib
from typing import Literal, Optional, Sequence, TypedDict, Union, final

import numpy as np
import numpy.typing as npt

_Path = Union[str, "os.PathLike[str]"]
_Floats = npt.ArrayLike
_Method = Literal["reference", "bspvt", "wang", "unshadowed", "ratio", "hybrid"]
_ShMethod = Literal["bspvt", "wang", "unshadowed", "ratio", "hybrid"]

__all__ = [
    "Brdf",
    "Error",
    "FrameStats",
    "MAX_ORDER",
    "METHODS",
    "SHARD_CHUNK",
    "Scene",
    "__version__",
    "_read_exr",
    "sh_polygon",
    "shard_range",
]

MAX_ORDER: int
"""Highest supported SH order (bands 0 … MAX_ORDER − 1)."""

METHODS: list[tuple[str, str]]
"""Every rendering method as ``(name, role)``, the reference first: roles are
``"reference"``, ``"proposed"``, ``"baseline"`` and ``"floor"``."""

SHARD_CHUNK: int
"""Vertices per chunk of a sharded precomputation (shards are whole chunks)."""

__version__: str

class Error(Exception):
    """polylight's error for everything that is not a bad argument
    (``ValueError``) or a missing file (``FileNotFoundError``): malformed or
    stale files, missing precomputation, failed writes. The message is the
    one the ``polylight`` command-line tool prints."""

def sh_polygon(vertices: _Floats, order: int) -> npt.NDArray[np.float64]:
    """The ``order²`` integrals ``∫_P Y_k(ω) dω`` (real SH, Condon–Shortley
    phase, index ``k = l² + l + m``) over the spherical polygon with vertex
    directions ``vertices`` (``(k, 3)``, counter-clockwise seen from
    outside; normalised), exactly as ``polylight sh polygon``.

    Raises ``ValueError`` for an order outside 1 … MAX_ORDER, fewer than 3
    vertices, non-finite coordinates or an invalid polygon."""

def shard_range(shard: int, shards: int, vertices: int) -> tuple[int, int]:
    """The input vertices ``(start, end)`` of shard ``shard`` of ``shards`` of
    a scene with ``vertices`` vertices (``polylight precompute --shard``):
    whole chunks of ``SHARD_CHUNK`` vertices, split as evenly as possible."""

def _read_exr(path: _Path) -> npt.NDArray[np.float32]:
    """Reads a polylight OpenEXR as ``(height, width, 4)`` float32 (RGB + alpha)."""

@final
class Brdf:
    """An isotropic BRDF: a measured MERL table or an analytic model.

    Directions are in the local shading frame (z = the surface normal) and
    both point away from the surface."""

    @staticmethod
    def load(path: _Path, lookup: Literal["nearest", "trilinear"] = "nearest") -> "Brdf":
        """Loads a MERL file (``.binary`` or ``.binary.gz``)."""
    @staticmethod
    def builtin(
        name: Literal["fruitwood", "lambert", "ggx"],
        *,
        albedo: Optional[Sequence[float]] = None,
        roughness: Optional[float] = None,
        specular: Optional[Sequence[float]] = None,
        eta: Optional[Sequence[float]] = None,
        k: Optional[Sequence[float]] = None,
    ) -> "Brdf":
        """A built-in BRDF by the scene file's material ``type``:
        ``"fruitwood"`` (the fruitwood-241 stand-in), ``"lambert"``
        (``albedo``, default 0.5), ``"ggx"`` (``roughness`` default 0.2 and
        ``specular`` F0 default (0.9, 0.6, 0.3), or ``eta`` and ``k``)."""
    def eval(self, wi: _Floats, wo: _Floats) -> npt.NDArray[np.float64]:
        """``f_r`` (1/sr, no cosine) per RGB channel for ``(n, 3)`` (or
        ``(3,)``) incident ``wi`` and outgoing ``wo``; rows normalised;
        returns ``(n, 3)`` (``(3,)`` for two single directions)."""
    def project(
        self,
        order: int,
        bins: int = 90,
        *,
        n_theta: int = 256,
        n_phi: int = 512,
        threads: int = 0,
        progress: bool = False,
    ) -> npt.NDArray[np.float64]:
        """The SH table of ``f_r · cos θi`` (paper eq. 4, ``polylight brdf
        project``): ``(bins, order·(order+1)/2, 3)``, coefficients with
        ``m ≥ 0`` at triangular index ``l·(l+1)/2 + m``, for
        ``θo = (t + ½)·90°/bins``."""
    def describe(self) -> str:
        """What the BRDF is (model and parameters, or the MERL file)."""

@final
class FrameStats:
    """Timings (seconds) and counters of one frame (``Scene.frame``)."""

    @property
    def primary_s(self) -> float: ...
    @property
    def light_s(self) -> float: ...
    @property
    def view_s(self) -> float: ...
    @property
    def visible_points(self) -> int: ...
    @property
    def light_points(self) -> int: ...
    @property
    def pieces(self) -> int: ...
    @property
    def integrated(self) -> int: ...
    @property
    def edges(self) -> int: ...
    @property
    def ray_evaluations(self) -> int: ...
    @property
    def shadow_rays(self) -> int: ...

class _PrecomputeResult(TypedDict):
    """What ``Scene.precompute`` did (not a runtime class)."""

    cached: bool
    seconds: float
    replaced: Optional[str]
    points: int
    cache: pathlib.Path

class _MergeResult(TypedDict):
    """What ``Scene.merge_shards`` did (not a runtime class)."""

    parts: int
    points: int
    cache: pathlib.Path

class _LightInfo(TypedDict):
    """One entry of ``Scene.lights`` (not a runtime class)."""

    vertices: npt.NDArray[np.float64]
    radiance: tuple[float, float, float]
    two_sided: bool

@final
class Scene:
    """A scene file opened for rendering (the engine's live ``Renderer``).
    Work runs on the scene's own thread pool with the GIL released;
    results are bit-identical for any number of threads."""

    @staticmethod
    def load(path: _Path, *, threads: int = 0, bins: int = 90, cache_dir: Optional[_Path] = None) -> "Scene":
        """Opens a scene file (strict TOML)."""
    @property
    def path(self) -> pathlib.Path: ...
    @property
    def cache_path(self) -> pathlib.Path:
        """The scene file with extension ``.bspvt`` (``polylight precompute``'s)."""
    @property
    def threads(self) -> int: ...
    @property
    def shading(self) -> Literal["vertex", "pixel", "sample"]:
        """Where ``frame()`` evaluates the BRDF (``--shading``); frames
        default to ``"vertex"``, ``render`` sets it."""
    @shading.setter
    def shading(self, mode: Literal["vertex", "pixel", "sample"]) -> None: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def num_vertices(self) -> int: ...
    @property
    def num_triangles(self) -> int: ...
    @property
    def num_points(self) -> int:
        """Shading points (input vertices plus refined ones)."""
    @property
    def has_visibility(self) -> bool: ...
    @property
    def material_notes(self) -> list[str]: ...
    @property
    def light_warnings(self) -> list[str]:
        """One line per light with scene geometry behind it (there ``visibility="infinity"`` darkens it)."""
    @property
    def lights(self) -> list[_LightInfo]: ...
    def precompute(
        self,
        resolution: int = 16,
        threshold: float = 1e-3,
        sh_orders: Sequence[int] = (),
        refine: bool = False,
        progress: bool = True,
        *,
        mode: Literal["image", "exact"] = "image",
        supersampling: int = 1,
        refine_steps: int = 2,
        max_vertices: Optional[int] = None,
        refine_threshold: float = 0.06,
        cache: Optional[_Path] = None,
    ) -> _PrecomputeResult:
        """Loads the precomputed visibility from ``cache`` (default
        ``cache_path``) when it matches, else computes and writes it (the
        file and key of ``polylight precompute``)."""
    def precompute_shard(
        self,
        shard: int,
        shards: int,
        resolution: int = 16,
        threshold: float = 1e-3,
        sh_orders: Sequence[int] = (),
        progress: bool = False,
        *,
        mode: Literal["image", "exact"] = "image",
        supersampling: int = 1,
        refine_steps: int = 2,
    ) -> bytes:
        """The cache file (bytes) of shard ``shard`` of ``shards`` of the input
        vertices, as ``polylight precompute SCENE --shard SHARD/SHARDS`` writes
        it; join the parts with ``merge_shards``."""
    def merge_shards(
        self,
        parts: Sequence[Union[bytes, _Path]],
        resolution: int = 16,
        threshold: float = 1e-3,
        sh_orders: Sequence[int] = (),
        *,
        mode: Literal["image", "exact"] = "image",
        supersampling: int = 1,
        refine_steps: int = 2,
        cache: Optional[_Path] = None,
    ) -> _MergeResult:
        """Joins shard parts (bytes of ``precompute_shard`` or files of
        ``polylight precompute --shard``) into the scene's cache — the bytes
        of ``precompute`` — writes it atomically and uses it; refuses parts
        of other settings, scenes or shard plans."""
    def visibility_key(
        self,
        shard: int = 0,
        shards: int = 1,
        resolution: int = 16,
        threshold: float = 1e-3,
        sh_orders: Sequence[int] = (),
        *,
        mode: Literal["image", "exact"] = "image",
        supersampling: int = 1,
        refine_steps: int = 2,
    ) -> str:
        """The key (JSON) a cache of shard ``shard`` of ``shards`` with these
        settings records: everything its bytes depend on."""
    def render(
        self,
        method: _Method,
        order: int = 4,
        spp: int = 1024,
        pixel_filter: Literal["box", "gaussian", "point"] = "box",
        pixel_samples: Optional[int] = None,
        *,
        edge_samples: Optional[int] = None,
        shading: Literal["pixel", "vertex", "sample"] = "pixel",
        seed: int = 0,
        visibility: Literal["infinity", "light"] = "light",
        per_vertex: bool = False,
        brdf_window: bool = False,
        shadow_rays: int = 4,
        cache: Optional[_Path] = None,
        progress: bool = True,
    ) -> npt.NDArray[np.float32]:
        """An image as ``polylight render --method METHOD``:
        ``(height, width, 4)`` float32, linear RGB + alpha."""
    def frame(self, method: _ShMethod, order: int = 4) -> FrameStats:
        """One frame of an SH method with the current lights and camera
        (incremental: only what changed is recomputed)."""
    def image(self) -> npt.NDArray[np.float32]:
        """The last frame's image, ``(height, width, 4)`` float32: per-point
        radiance interpolated (``shading = "vertex"``) or shaded per pixel."""
    def radiance(self) -> npt.NDArray[np.float32]:
        """The last frame's radiance per shading point, ``(num_points, 3)``;
        raises ``polylight.Error`` unless that frame was vertex shaded and the
        camera and film have not changed since."""
    def visible_points(self) -> npt.NDArray[np.uint32]:
        """The shading points the camera sees."""
    def set_light(self, index: int, vertices: _Floats, radiance: _Floats, two_sided: bool = False) -> None:
        """Replaces light ``index`` (a planar convex polygon, constant RGB radiance)."""
    def set_camera(
        self,
        eye: _Floats,
        target: _Floats,
        up: _Floats,
        fov_y: float,
        width: Optional[int] = None,
        height: Optional[int] = None,
    ) -> None:
        """Replaces the camera (look-at, vertical field of view in degrees)."""
