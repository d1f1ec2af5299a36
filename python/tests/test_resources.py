"""Memory, threads, the GIL and Ctrl-C: no growth over 1,000 renders, the
same bits for 1 and 2 threads, other Python threads run during a render,
and KeyboardInterrupt stops a precomputation."""

import _thread
import os
import signal
import threading
import time

import numpy as np
import pytest

import polylight
from conftest import copy_blocker

PAGE = os.sysconf("SC_PAGE_SIZE")

# Allowed RSS growth over 1,000 calls after warming up: one leaked image per
# call (48 × 64 × 4 float32 = 48 KiB) would be 47 MiB; allocator noise is far
# below this bound.
LEAK_BOUND_BYTES = 8 << 20

# A call that held the GIL would stop the ticker thread for its whole length
# (0 ticks); released, the ticker ticks about once per millisecond (its
# sleep; measured 2.4 ms on this loaded 2-core machine). Require a tenth.
GIL_FREE_FRACTION = 0.1
TICK_S = 0.001

# Ctrl-C must stop the precomputation well before it would finish on its own:
# one chunk of 64 vertices per worker finishes first.
INTERRUPT_LATENCY_S = 2.0


def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE


def threads_now():
    with open("/proc/self/status") as f:
        return int(next(line for line in f if line.startswith("Threads:")).split()[1])


@pytest.fixture(scope="module")
def precomputed(tmp_path_factory):
    scene = copy_blocker(tmp_path_factory.mktemp("res"))
    polylight.Scene.load(scene).precompute(resolution=8, progress=False)
    return scene


def test_no_leak_over_1000_renders(precomputed):
    s = polylight.Scene.load(precomputed)
    quad = s.lights[0]["vertices"]

    def step(i):
        # A light move (light step), a render, and the per-point radiance.
        s.set_light(0, quad + [0.001 * (i % 7), 0.0, 0.0], [4.0, 4.0, 4.0])
        img = s.render("bspvt", 4, shading="vertex", progress=False)
        rad = s.radiance()
        return img, rad

    for i in range(100):
        step(i)
    before = rss()
    for i in range(1000):
        img, rad = step(i)
    grown = rss() - before
    assert img.shape == (48, 64, 4) and rad.shape == (s.num_points, 3)
    assert grown < LEAK_BOUND_BYTES, f"RSS grew by {grown / 2**20:.1f} MiB over 1,000 renders"


def test_scenes_release_their_memory_and_threads(precomputed):
    def cycle():
        s = polylight.Scene.load(precomputed, threads=2)
        s.render("bspvt", progress=False)

    for _ in range(10):
        cycle()
    time.sleep(0.2)
    rss0, threads0 = rss(), threads_now()
    for _ in range(100):
        cycle()
    time.sleep(0.2)  # pool threads exit asynchronously after the pool is dropped
    assert threads_now() <= threads0 + 2
    assert rss() - rss0 < LEAK_BOUND_BYTES


def test_same_bits_for_one_and_two_threads(tmp_path):
    a = polylight.Scene.load(copy_blocker(tmp_path / "a"), threads=1)
    b = polylight.Scene.load(copy_blocker(tmp_path / "b"), threads=2)
    assert (a.threads, b.threads) == (1, 2)
    for s in (a, b):
        s.precompute(resolution=8, sh_orders=[4], refine=True, progress=False)
    assert (tmp_path / "a" / "blocker.bspvt").read_bytes() == (tmp_path / "b" / "blocker.bspvt").read_bytes()
    for method in ("bspvt", "wang", "unshadowed"):
        np.testing.assert_array_equal(a.render(method, progress=False), b.render(method, progress=False))
    for s in (a, b):
        s.shading = "vertex"
        s.frame("bspvt", 4)
    np.testing.assert_array_equal(a.radiance(), b.radiance())
    ref = dict(spp=16, progress=False)
    np.testing.assert_array_equal(a.render("reference", **ref), b.render("reference", **ref))
    brdf = polylight.Brdf.builtin("fruitwood")
    np.testing.assert_array_equal(brdf.project(4, 9, threads=1), brdf.project(4, 9, threads=2))


def test_other_threads_run_during_a_render(precomputed):
    s = polylight.Scene.load(precomputed, threads=1)
    ticks = []
    stop = threading.Event()

    def ticker():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(TICK_S)

    t = threading.Thread(target=ticker)
    t.start()
    try:
        time.sleep(0.05)
        start = time.perf_counter()
        s.render("reference", spp=256, progress=False)
        end = time.perf_counter()
    finally:
        stop.set()
        t.join()
    during = sum(start <= x <= end for x in ticks)
    assert end - start > 0.05, "the render is too quick to tell"
    assert during > GIL_FREE_FRACTION * (end - start) / TICK_S, (during, end - start)


def _interrupted_precompute(s: polylight.Scene) -> tuple[list[float], float, bool]:
    """`s.precompute(resolution=96)` with Ctrl-C from a timer thread at
    0.3 s: (when the interrupt fired, when the call ended, whether it raised
    KeyboardInterrupt). A timer that fires only after the call returned
    (scheduled late on a loaded machine) has its interrupt caught here."""
    fired: list[float] = []

    def fire() -> None:
        fired.append(time.perf_counter())
        _thread.interrupt_main()

    # Python's own Ctrl-C handler, whatever the process inherited: a shell
    # that starts a job in the background makes it ignore SIGINT, and then
    # `interrupt_main` does nothing.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.3, fire)
    timer.start()
    try:
        try:
            s.precompute(resolution=96, progress=False)
        except KeyboardInterrupt:
            return fired, time.perf_counter(), True
        end = time.perf_counter()
        try:
            timer.join()
            time.sleep(0.1)  # a late interrupt lands here
        except KeyboardInterrupt:
            pass
        return fired, end, False
    finally:
        signal.signal(signal.SIGINT, previous)


def test_keyboard_interrupt_stops_precomputation(tmp_path):
    scene = copy_blocker(tmp_path / "s")
    # R = 96: ~16 M rays, about 1.7 s on 2 cores; interrupted after 0.3 s.
    # One retry (a fresh scene, no cache) when the timer thread itself fired
    # only after the call had finished; an interrupt that fired during the
    # call must stop it.
    for _ in range(2):
        s = polylight.Scene.load(scene)
        fired, end, raised = _interrupted_precompute(s)
        if raised:
            break
        assert not fired or fired[0] > end, (
            f"Ctrl-C {end - fired[0]:.3f} s before the call ended was ignored")
        scene.with_suffix(".bspvt").unlink(missing_ok=True)
    assert raised, "the timer thread fired late twice"
    assert end - fired[0] < INTERRUPT_LATENCY_S, end - fired[0]
    assert not scene.with_suffix(".bspvt").exists()
    # The scene still works.
    s.precompute(resolution=8, progress=False)
    assert s.render("bspvt", progress=False)[..., :3].max() > 0


def test_one_scene_from_several_python_threads(precomputed):
    s = polylight.Scene.load(precomputed)
    want = s.render("bspvt", progress=False)
    results, errors = [], []

    def work():
        try:
            for _ in range(20):
                results.append(s.render("bspvt", progress=False))
                s.frame("bspvt")
        except Exception as e:  # noqa: BLE001 — reported below
            errors.append(e)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors and len(results) == 80
    for r in results:
        np.testing.assert_array_equal(r, want)
