"""The visibility precomputation on a Dask cluster (``dask.distributed``).

:func:`precompute` splits a scene's input vertices into shards — contiguous
ranges of whole chunks of :data:`polylight.SHARD_CHUNK` vertices, as
``polylight precompute --shard K/N`` — runs each shard as a Dask task
(:meth:`polylight.Scene.precompute_shard` on a worker, which returns the
part's cache file as bytes), gathers the parts and joins them on the client
(:meth:`polylight.Scene.merge_shards`, ``polylight precompute --merge``)
into the scene's cache: byte for byte the file of
:meth:`polylight.Scene.precompute` and of ``polylight precompute SCENE``.

**The scene's files must be readable on every worker at the same path** as
on the client — the scene file, its meshes and its MERL files (a shared
filesystem, or the same copy on each machine): a task loads the scene from
that path. A task checks that its scene is the client's (same occluding
geometry, same vertices) before it computes, and the merge checks every
part again, so a worker that sees other files fails with a message instead
of producing a wrong cache.

Tasks are pure: a task's result depends only on what its key is derived
from (:meth:`polylight.Scene.visibility_key`, plus a token of the call), so
retries and lost workers recompute the same bytes. Each worker process keeps the last
scene it loaded, so its later shards skip the scene load.

This module needs ``dask`` and ``distributed`` (``pip install
"dask[distributed]"``); ``import polylight`` does not.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import threading
import time
import uuid
from typing import TYPE_CHECKING, Any, Optional, Sequence, TypedDict, Union

from ._polylight import SHARD_CHUNK, Error, Scene

if TYPE_CHECKING:
    import distributed

__all__ = ["DEFAULT_RETRIES", "SHARDS_PER_THREAD", "default_shards", "precompute"]

#: Default shards per worker thread: several per thread, so that a slow
#: shard (vertices with complex visibility) or a lost worker delays the end
#: by a fraction of a thread's share, and the progress bar moves.
SHARDS_PER_THREAD = 4

#: Default ``retries`` of each task: how often Dask reruns a shard whose
#: task raised (a lost worker is handled apart, by the scheduler's
#: ``distributed.scheduler.allowed-failures``).
DEFAULT_RETRIES = 3

_Path = Union[str, "os.PathLike[str]"]


class DistributedResult(TypedDict):
    """What :func:`precompute` did."""

    shards: int
    seconds: float
    points: int
    cache: pathlib.Path


def default_shards(vertices: int, threads: int) -> int:
    """The default number of shards of a scene with ``vertices`` input
    vertices on a cluster of ``threads`` worker threads:
    :data:`SHARDS_PER_THREAD` per thread, at most one per chunk of
    :data:`polylight.SHARD_CHUNK` vertices, at least 1."""
    return max(1, min(SHARDS_PER_THREAD * max(threads, 1), math.ceil(vertices / SHARD_CHUNK)))


def precompute(
    scene: Union[Scene, _Path],
    client: "distributed.Client",
    shards: Optional[int] = None,
    resolution: int = 16,
    threshold: float = 1e-3,
    sh_orders: Sequence[int] = (),
    progress: bool = True,
    *,
    mode: str = "image",
    supersampling: int = 1,
    refine_steps: int = 2,
    output: Optional[_Path] = None,
    retries: int = DEFAULT_RETRIES,
    timeout: Optional[float] = None,
) -> DistributedResult:
    """Precomputes the visibility of ``scene`` on the Dask cluster of
    ``client`` and writes it atomically to ``output`` (default
    ``scene.cache_path``, the file of ``Scene.precompute`` and ``polylight
    precompute``, which render from it), and installs it in ``scene`` when a
    :class:`polylight.Scene` is given.

    ``scene``: a :class:`polylight.Scene` or the path of a scene file; its
    files must be readable at the same path on every worker (module docs).
    ``shards``: how many tasks (default :func:`default_shards` of the
    threads of the workers connected now; at most one per
    :data:`polylight.SHARD_CHUNK` vertices, more are clamped). ``resolution``, ``threshold``,
    ``sh_orders``, ``mode``, ``supersampling`` and ``refine_steps`` are
    :meth:`polylight.Scene.precompute`'s (refinement runs serially after
    merging: call ``Scene.precompute(refine=True)`` on the result).
    ``progress``: Dask's progress bar (``distributed.progress``) on stdout.
    ``retries``: reruns of a task that raised. ``timeout``: seconds to wait
    for all shards before cancelling them and raising ``TimeoutError``
    (default: no limit).

    Each task runs on one worker with as many threads as that worker has
    (``nthreads``), one task at a time per worker process; the result is
    the same bytes for any cluster, shard count or thread count. Always computes (a valid existing cache is
    replaced by the same bytes).

    Returns a dict: ``shards``, ``seconds`` (wall time, submit to written),
    ``points`` (shading points) and ``cache`` (the file). Raises
    ``polylight.Error`` when a worker cannot read the scene or reads other
    files than the client, or a part does not merge; a task's own exception
    after its retries; ``ValueError`` for bad settings.
    """
    import dask.base
    import distributed

    if not isinstance(scene, Scene):
        scene = Scene.load(scene)
    path = os.path.abspath(os.fspath(scene.path))
    settings: dict[str, Any] = {
        "resolution": resolution,
        "threshold": threshold,
        "sh_orders": tuple(sh_orders),
        "mode": mode,
        "supersampling": supersampling,
        "refine_steps": refine_steps,
    }
    if retries < 0:
        raise ValueError(f"retries must be ≥ 0, got {retries}")
    if timeout is not None and not timeout > 0:
        raise ValueError(f"timeout must be > 0 seconds, got {timeout}")
    vertices = scene.num_vertices
    if shards is None:
        shards = default_shards(vertices, sum(client.nthreads().values()))
    elif shards < 1:
        raise ValueError(f"shards must be ≥ 1, got {shards}")
    shards = min(shards, max(1, math.ceil(vertices / SHARD_CHUNK)))
    # The keys checked on the workers also validate the settings here, early.
    expected = [scene.visibility_key(k, shards, **settings) for k in range(shards)]
    start = time.perf_counter()
    # Task keys: the shard's inputs, plus a token of this call. Reusing the
    # keys of an earlier call whose futures were just cancelled (after a
    # failure) races with that cancellation in the scheduler, which then
    # cancels the new tasks too; the tasks themselves stay pure, so Dask's
    # retries of a failed one are safe.
    call = uuid.uuid4().hex[:12]
    futures = [
        client.submit(
            _shard_task,
            path,
            k,
            shards,
            settings,
            expected[k],
            key=f"polylight-shard-{dask.base.tokenize(path, k, shards, expected[k])}-{call}",
            pure=True,
            retries=retries,
        )
        for k in range(shards)
    ]
    try:
        bar = _start_progress(futures) if progress else None
        try:
            distributed.wait(futures, timeout=timeout)
        except distributed.TimeoutError:
            raise TimeoutError(
                f"polylight.distributed.precompute: {sum(not f.done() for f in futures)} of {shards} shards "
                f"not done after {timeout} s"
            ) from None
        finally:
            if bar is not None:
                bar.join(_PROGRESS_JOIN_S)
        parts = client.gather(futures)
    except BaseException:
        client.cancel(futures)  # stop what still runs; results are released with the futures
        raise
    merged = scene.merge_shards(parts, **settings, cache=output)
    return {
        "shards": shards,
        "seconds": time.perf_counter() - start,
        "points": merged["points"],
        "cache": merged["cache"],
    }


#: Seconds to wait for the progress bar's thread to draw its last state once
#: the shards are done (it polls the scheduler every 100 ms).
_PROGRESS_JOIN_S = 2.0


def _start_progress(futures: "list[distributed.Future[bytes]]") -> threading.Thread:
    """Dask's text progress bar (``distributed.progress``, which blocks
    until the futures finish) on a daemon thread, so that the caller can
    wait with a timeout meanwhile."""
    import distributed

    def show() -> None:
        try:
            distributed.progress(futures, notebook=False)
        except Exception:  # noqa: BLE001 — a failed bar must not fail the run; the wait reports errors
            pass

    t = threading.Thread(target=show, name="polylight-progress", daemon=True)
    t.start()
    return t


# -- on the workers ---------------------------------------------------------

#: The scene a worker process loaded last, by (path, threads).
_WORKER_SCENE: dict[tuple[str, int], Scene] = {}
_WORKER_LOCK = threading.Lock()
#: One shard at a time per worker process, each on all of the worker's
#: threads (the scene's pool). Several Python threads calling into one
#: Scene at once can deadlock its pool (a pool thread waiting inside one
#: call picks up another call's job, which waits for the scene's lock that
#: the first holds), so a worker's task threads take turns here.
_COMPUTE_LOCK = threading.Lock()


def _shard_task(path: str, shard: int, shards: int, settings: dict[str, Any], expected: str) -> bytes:
    """A task: the part file of shard ``shard`` of ``shards`` of the scene
    at ``path``, after checking that the worker's scene is the client's
    (its key is ``expected``)."""
    try:
        import distributed

        worker = distributed.get_worker()
        # Worker.state.nthreads since distributed 2022.11, Worker.nthreads before.
        threads = int(getattr(getattr(worker, "state", worker), "nthreads"))
    except ValueError:  # not on a worker (e.g. run inline): all cores
        threads = 0
    with _COMPUTE_LOCK:
        scene = _worker_scene(path, threads, shard, shards, settings, expected)
        return scene.precompute_shard(shard, shards, progress=False, **settings)


def _worker_scene(
    path: str, threads: int, shard: int, shards: int, settings: dict[str, Any], expected: str
) -> Scene:
    """The worker's scene at ``path``: the one it loaded last if it still
    has the client's key, else loaded anew (the files may have changed)."""
    with _WORKER_LOCK:
        scene = _WORKER_SCENE.get((path, threads))
        found = None if scene is None else scene.visibility_key(shard, shards, **settings)
        if found != expected:
            _WORKER_SCENE.clear()
            try:
                scene = Scene.load(path, threads=threads)
            except FileNotFoundError as e:
                raise Error(
                    f"{_where()}: {e} — the scene's files must be readable at the same path on every worker "
                    "(a shared filesystem)"
                ) from e
            _WORKER_SCENE[(path, threads)] = scene
            found = scene.visibility_key(shard, shards, **settings)
    if found != expected:
        raise Error(
            f"{_where()}: {path} is not the scene the client loaded ({_key_difference(found, expected)}); "
            "the scene's files must be the same on every worker (a shared filesystem)"
        )
    assert scene is not None
    return scene


def _where() -> str:
    try:
        import distributed

        return f"worker {distributed.get_worker().address}"
    except ValueError:
        return "polylight.distributed"


def _key_difference(found: str, expected: str) -> str:
    """Which input of two visibility keys (JSON) differs, in words."""
    f, e = json.loads(found), json.loads(expected)
    if f["occluders"] != e["occluders"]:
        return "other occluding geometry"
    if f["total"] != e["total"]:
        return f"{f['total']} vertices, the client's has {e['total']}"
    if f["points"] != e["points"]:
        return "other vertex positions or normals"
    return "another precomputation version"
