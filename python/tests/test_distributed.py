"""polylight.distributed on a local Dask cluster (two worker processes, one
thread each): the cache equals the single-process one byte for byte
(Scene.precompute and the CLI), also after a worker process dies mid-run
and after a task fails once; parts of other settings, scenes or shard plans
do not merge; a hung task times out instead of hanging the suite.

Faults are injected by a worker plugin that wraps the task function on the
workers; it acts only on marker files a test creates (kill-K: the worker
running shard K exits at once; raise-K: that task raises; hang-K: that task
waits while the file exists), each consumed by the first attempt."""

import contextlib
import logging
import os
import signal
import sys
import time
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")
import cloudpickle  # noqa: E402 — a dependency of distributed

import polylight  # noqa: E402
import polylight.distributed as pd  # noqa: E402
from conftest import copy_blocker  # noqa: E402

# A floor of 40² cells: 1681 + 9 vertices, 7 chunks of SHARD_CHUNK — enough
# for uneven shard plans. R = 8 with SH visibility to order 2 keeps every
# precomputation well under a second.
FLOOR_CELLS = 40
SETTINGS = dict(resolution=8, sh_orders=(2,), refine_steps=1)
CLI_SETTINGS = ("--resolution", "8", "--sh-orders", "2", "--refine-steps", "1")

# No test (cluster start included) may take longer: a hung cluster fails
# the test instead of hanging the suite.
TEST_TIMEOUT_S = 60
# Seconds a distributed run may take in these tests (well above the ~1 s they take).
RUN_TIMEOUT_S = 30
# Seconds of the timeout test's wait for a task that never finishes.
HANG_TIMEOUT_S = 1.0

# The plugin below is pickled by value, so workers need not import this module.
cloudpickle.register_pickle_by_value(sys.modules[__name__])


class FaultInjection(distributed.WorkerPlugin):
    """Wraps polylight.distributed._shard_task on each worker (started or
    restarted) to act on the marker files in `markers` (module docs)."""

    def __init__(self, markers):
        self.markers = markers

    def setup(self, worker):
        import polylight.distributed as module

        task, markers = module._shard_task, Path(self.markers)

        def claim(name):
            # os.rename is atomic: exactly one attempt claims a marker.
            try:
                os.rename(markers / name, markers / f"{name}.done")
                return True
            except FileNotFoundError:
                return False

        def faulty(path, shard, shards, settings, expected):
            if claim(f"kill-{shard}"):
                os._exit(1)
            if claim(f"raise-{shard}"):
                raise RuntimeError(f"injected failure of shard {shard}")
            while (markers / f"hang-{shard}").exists():
                time.sleep(0.05)
            return task(path, shard, shards, settings, expected)

        module._shard_task = faulty


@contextlib.contextmanager
def deadline(seconds):
    """Raises TimeoutError in the main thread after `seconds` (SIGALRM)."""

    def expire(signum, frame):
        raise TimeoutError(f"took longer than {seconds} s (hung cluster?)")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture(autouse=True)
def time_limit():
    with deadline(TEST_TIMEOUT_S):
        yield


@pytest.fixture(scope="module")
def markers(tmp_path_factory):
    return tmp_path_factory.mktemp("markers")


@pytest.fixture(scope="module")
def client(markers):
    with deadline(TEST_TIMEOUT_S):
        cluster = distributed.LocalCluster(
            n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0", silence_logs=logging.CRITICAL
        )
        c = distributed.Client(cluster, timeout=RUN_TIMEOUT_S)
        c.register_plugin(FaultInjection(str(markers)))
    yield c
    with deadline(TEST_TIMEOUT_S):
        c.close()
        cluster.close()


@pytest.fixture(scope="module")
def reference(cli, tmp_path_factory):
    """The single-process cache of the 40² scene: Scene.precompute's bytes,
    checked equal to the CLI's."""
    a = copy_blocker(tmp_path_factory.mktemp("ref_py"), FLOOR_CELLS)
    b = copy_blocker(tmp_path_factory.mktemp("ref_cli"), FLOOR_CELLS)
    polylight.Scene.load(a).precompute(**SETTINGS, progress=False)
    cli("precompute", b, *CLI_SETTINGS, "-q")
    want = a.with_suffix(".bspvt").read_bytes()
    assert b.with_suffix(".bspvt").read_bytes() == want
    return want


@pytest.fixture
def scene(tmp_path):
    return copy_blocker(tmp_path / "scene", FLOOR_CELLS)


def run(scene, client, **kwargs):
    kwargs = {**SETTINGS, "progress": False, "timeout": RUN_TIMEOUT_S, **kwargs}
    return pd.precompute(scene, client, **kwargs)


def test_default_shards():
    assert polylight.SHARD_CHUNK == 256
    assert pd.default_shards(1690, 2) == 7  # bounded by the 7 chunks
    assert pd.default_shards(100_000, 2) == 2 * pd.SHARDS_PER_THREAD
    assert pd.default_shards(10, 0) == 1


def test_cache_is_the_single_process_one(scene, client, reference, capsys):
    r = run(scene, client, progress=True)
    assert r["shards"] == 7 and r["points"] == 1690 and r["cache"] == scene.with_suffix(".bspvt")
    assert scene.with_suffix(".bspvt").read_bytes() == reference
    assert "100% Completed" in capsys.readouterr().out  # Dask's progress bar
    # Any shard count (clamped to the chunks), an explicit output, a Scene given.
    s = polylight.Scene.load(scene)
    for shards, out in [(3, "three.bspvt"), (100, "many.bspvt"), (1, "one.bspvt")]:
        r = run(s, client, shards=shards, output=scene.parent / out)
        assert r["shards"] == min(shards, 7) and r["cache"] == scene.parent / out
        assert (scene.parent / out).read_bytes() == reference, shards
    # The Scene uses it: the render of the single-process cache.
    assert s.has_visibility
    ref = polylight.Scene.load(scene)
    ref.precompute(**SETTINGS, progress=False)
    assert (s.render("bspvt", progress=False) == ref.render("bspvt", progress=False)).all()


def test_a_worker_with_two_threads(scene, reference):
    """Two task threads of one worker share its scene (they take turns, each
    on the worker's 2 threads)."""
    with deadline(TEST_TIMEOUT_S), distributed.LocalCluster(
        n_workers=1, processes=True, threads_per_worker=2, dashboard_address=":0", silence_logs=logging.CRITICAL
    ) as cluster, distributed.Client(cluster, timeout=RUN_TIMEOUT_S) as c:
        assert run(scene, c)["shards"] == 7
    assert scene.with_suffix(".bspvt").read_bytes() == reference


def test_survives_a_killed_worker(scene, client, markers, reference):
    client.wait_for_workers(2, timeout=RUN_TIMEOUT_S)
    before = set(client.scheduler_info()["workers"])
    (markers / "kill-2").touch()
    run(scene, client, retries=0)  # a lost worker is rescheduled, not retried
    assert (markers / "kill-2.done").exists()  # a worker process did die
    client.wait_for_workers(2, timeout=RUN_TIMEOUT_S)
    assert set(client.scheduler_info()["workers"]) != before  # the nanny replaced it
    assert scene.with_suffix(".bspvt").read_bytes() == reference


def test_retries_a_failed_task(scene, client, markers, reference):
    (markers / "raise-1").touch()
    (markers / "raise-4").touch()
    run(scene, client, retries=1)
    assert (markers / "raise-1.done").exists() and (markers / "raise-4.done").exists()
    assert scene.with_suffix(".bspvt").read_bytes() == reference
    # Without retries the task's exception is raised, and nothing is written.
    (markers / "raise-3").touch()
    out = scene.parent / "failed.bspvt"
    with pytest.raises(RuntimeError, match="injected failure of shard 3"):
        run(scene, client, retries=0, output=out)
    assert not out.exists()


def test_a_hung_task_times_out(scene, client, markers):
    hang = markers / "hang-0"
    hang.touch()
    try:
        t = time.perf_counter()
        with pytest.raises(TimeoutError, match=r"of 7 shards not done after 1.0 s"):
            run(scene, client, timeout=HANG_TIMEOUT_S)
        assert time.perf_counter() - t < RUN_TIMEOUT_S
    finally:
        hang.unlink()
    assert not scene.with_suffix(".bspvt").exists()


def test_workers_must_see_the_clients_files(scene, client):
    s = polylight.Scene.load(scene)
    floor = scene.parent / "blocker_floor.obj"
    floor.write_text(floor.read_text().replace("v -1 0 -1\n", "v -1 0.01 -1\n", 1))
    with pytest.raises(polylight.Error, match="is not the scene the client loaded .other occluding geometry.*shared"):
        run(s, client, retries=0)
    # A scene the workers cannot read at the client's path.
    scene.unlink()
    with pytest.raises(polylight.Error, match=r"worker tcp://.*blocker.toml.*must be readable at the same path on every"):
        run(s, client, retries=0)


# -- merging, without a cluster ---------------------------------------------


def parts(scene_path, plan, **settings):
    s = polylight.Scene.load(scene_path, threads=1)
    return [s.precompute_shard(k, n, **{**SETTINGS, **settings}) for k, n in plan]


def test_parts_are_the_clis_and_merge_as_the_cli(cli, scene, tmp_path, reference):
    plan = [(k, 3) for k in range(3)]
    mine = parts(scene, plan)
    files = []
    for (k, n), b in zip(plan, mine):
        f = tmp_path / f"part.{k}"
        cli("precompute", scene, *CLI_SETTINGS, "--shard", f"{k}/{n}", "-o", f, "-q")
        assert f.read_bytes() == b
        assert polylight.shard_range(k, n, 1690) == (k * 7 // 3 * 256, min((k + 1) * 7 // 3 * 256, 1690))
        files.append(f)
    s = polylight.Scene.load(scene)
    r = s.merge_shards(files[::-1], **SETTINGS)  # CLI files, any order
    assert r == {"parts": 3, "points": 1690, "cache": scene.with_suffix(".bspvt")}
    assert scene.with_suffix(".bspvt").read_bytes() == reference and s.has_visibility
    for k, b in enumerate(mine):
        (tmp_path / f"mine.{k}").write_bytes(b)
    cli("precompute", "--merge", *[tmp_path / f"mine.{k}" for k in range(3)], "-o", tmp_path / "m.bspvt")
    assert (tmp_path / "m.bspvt").read_bytes() == reference


def test_merge_refuses_foreign_parts(blocker, tmp_path):
    # The blocker scene: 298 vertices, 2 chunks.
    s = polylight.Scene.load(blocker, threads=1)
    cache = blocker.with_suffix(".bspvt")
    a0, a1 = parts(blocker, [(0, 2), (1, 2)])
    (b1,) = parts(blocker, [(1, 2)], resolution=9)
    other = copy_blocker(tmp_path / "other")
    floor = other.parent / "blocker_floor.obj"
    floor.write_text(floor.read_text().replace("v -1 0 -1\n", "v -1 0.01 -1\n", 1))
    o0, o1 = parts(other, [(0, 2), (1, 2)])
    (c1,) = parts(blocker, [(1, 3)])  # 0..256 of the plan into 3: overlaps a0

    def refused(items, message, error=polylight.Error, **settings):
        with pytest.raises(error, match=message):
            s.merge_shards(items, **{**SETTINGS, **settings})
        assert not cache.exists()

    refused([a0, b1], r"merging: parts\[1\] was precomputed with R=9 .* parts\[0\] with R=8")
    refused([a0, a1], r"precomputed with R=8 .*, but R=9 .* is required", resolution=9)
    refused([a0, a1], r"sh_order=2, but .*sh_order=4 is required", sh_orders=(4,))
    refused([a0, o1], r"parts\[1\] is of another scene \(geometry or point count\) than parts\[0\]")
    refused([o0, o1], r"the parts are not of this scene .*: made for other occluding geometry")
    refused([a0, c1], r"parts\[1\] covers points 0..256, which overlap the previous part")
    refused([a1], r"points 0..256 are in no part")
    refused([], r"no parts to merge")
    refused([a0, a1[:-1]], r"reading parts\[1\]: parts\[1\] is not a valid polylight cache: .*truncated")
    refused([a0, tmp_path / "none.0"], r"reading part .*none.0", FileNotFoundError)
    refused([a0, 3], r"parts\[1\]: expected bytes \(precompute_shard\) or a path, got int", ValueError)
    with pytest.raises(ValueError, match="shard 2 of 2: expected 0 ≤ shard < shards"):
        s.precompute_shard(2, 2)
    with pytest.raises(ValueError, match="shard 0 of 0"):
        polylight.shard_range(0, 0, 10)
    s.merge_shards([a1, a0], **SETTINGS)
    assert cache.exists()
    # Refinement after merging (serial) gives the cache of a refined precompute.
    r = s.precompute(**SETTINGS, refine=True, progress=False, cache=tmp_path / "refined.bspvt")
    assert not r["cached"] and r["replaced"] is None
    fresh = copy_blocker(tmp_path / "fresh")
    polylight.Scene.load(fresh, threads=1).precompute(**SETTINGS, refine=True, progress=False)
    assert (tmp_path / "refined.bspvt").read_bytes() == fresh.with_suffix(".bspvt").read_bytes()


def test_example_script(blocker, tmp_path):
    """examples/distributed_precompute.py runs and its caches agree."""
    import subprocess

    from conftest import REPO

    p = subprocess.run(
        [sys.executable, REPO / "examples" / "distributed_precompute.py", blocker, "--workers", "1",
         "--resolution", "8", "-o", tmp_path / "out"],
        capture_output=True, text=True, timeout=TEST_TIMEOUT_S,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    assert "1 worker(s): 2 shards" in p.stdout and "caches byte-identical" in p.stdout
    assert (tmp_path / "out" / "blocker.1.bspvt").read_bytes() == parts_merged(blocker)


def parts_merged(scene_path):
    """The blocker scene's cache at R = 8 (no SH), merged from its 2 shards in-process."""
    s = polylight.Scene.load(scene_path, threads=1)
    out = scene_path.parent / "inproc.bspvt"
    s.merge_shards([s.precompute_shard(k, 2, resolution=8) for k in range(2)], resolution=8, cache=out)
    return out.read_bytes()
