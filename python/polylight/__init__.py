"""polylight: noise-free rendering of polygonal area lights on meshes with
measured BRDFs — per-vertex BSPVT visibility with spherical-harmonics BRDFs
and analytic SH integrals over spherical polygons.

The package is a thin shell over the Rust engine (the same calls as the
``polylight`` command-line tool, with the same results and messages):

* :class:`Scene` — a scene file opened for rendering: ``precompute``,
  ``render``, and for interactive loops ``set_light`` / ``set_camera`` /
  ``frame`` / ``image`` / ``radiance``;
* :class:`Brdf` — MERL files and built-in models: ``eval``, ``project``;
* :func:`sh_polygon` — ``∫_P Y_k`` over a spherical polygon;
* :func:`shard_range` and :data:`SHARD_CHUNK` — the shards of a sharded
  precomputation (``Scene.precompute_shard`` / ``Scene.merge_shards``);
  :mod:`polylight.distributed` runs them on a Dask cluster;
* :class:`Error` — raised for everything that is not a bad argument
  (``ValueError``) or a missing file (``FileNotFoundError``).

Conventions (``ARCHITECTURE.md`` § Conventions): local shading frames have
z = the surface normal, directions point away from the surface, BRDF values
are ``f_r`` without the cosine, real SH with the Condon–Shortley phase at
index ``k = l² + l + m``, images are linear RGB + alpha with row 0 at the top.
"""

from ._polylight import (
    MAX_ORDER,
    METHODS,
    SHARD_CHUNK,
    Brdf,
    Error,
    FrameStats,
    Scene,
    __version__,
    _read_exr,
    sh_polygon,
    shard_range,
)

__all__ = [
    "MAX_ORDER",
    "METHODS",
    "SHARD_CHUNK",
    "Brdf",
    "Error",
    "FrameStats",
    "Scene",
    "__version__",
    "sh_polygon",
    "shard_range",
]
