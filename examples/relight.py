#!/usr/bin/env python3
"""Relighting with polylight: a first script.

Loads the committed blocker scene (scenes/blocker.toml: a floor, a square
blocker, a quad light; no external data), precomputes its visibility once,
then moves the light along a circle above the blocker and renders one frame
per position with the proposed method (BSPVT visibility + SH BRDF). Each
frame is tone-mapped exactly like the PNGs of the `polylight` CLI and saved
with matplotlib; a plot of the frame times ends the run.

    pip install ".[examples]"          # in the repository root: polylight and matplotlib
    python examples/relight.py         # → out/relight/frame_00.png …, frames.png, frame_times.png

Options: --frames N (24), --order n (4), --width W (256 pixels; the scene
file's camera is 64 × 48), --exposure stops (0), -o DIR.
"""

import argparse
import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no window
import matplotlib.pyplot as plt
import numpy as np

import polylight

REPO = Path(__file__).resolve().parents[1]

# The camera of scenes/blocker.toml (eye, target, up, vertical field of view
# in degrees), rendered larger than the file's 64 × 48.
CAMERA = dict(eye=(0.0, 2.2, 2.4), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov_y=45.0)

# sRGB OETF (IEC 61966-2-1): linear values at or below this use the linear
# segment (crates/polylight-core/src/tonemap.rs, SRGB_LINEAR_THRESHOLD).
SRGB_LINEAR_THRESHOLD = 0.0031308


def tonemap(image, exposure=0.0):
    """Linear RGB(A) → 8-bit sRGB, the CLI's PNG transform
    (crates/polylight-core/src/tonemap.rs): scale by 2^exposure, clamp to
    [0, 1] (NaN → 0), sRGB OETF, round(255 v)."""
    y = image[..., :3].astype(np.float64) * 2.0**exposure
    y = np.clip(np.nan_to_num(y, nan=0.0), 0.0, 1.0)
    v = np.where(y <= SRGB_LINEAR_THRESHOLD, 12.92 * y, 1.055 * y ** (1.0 / 2.4) - 0.055)
    return np.round(255.0 * v).astype(np.uint8)


def light_at(t, base, radius=0.6):
    """The scene's quad light moved to angle t on a circle of `radius`
    around its original centre, in its own plane (it keeps facing down)."""
    return base + np.array([radius * math.cos(t), 0.0, radius * math.sin(t)])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, default=REPO / "scenes" / "blocker.toml")
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--order", type=int, default=4, help="SH order n (bands 0 … n−1)")
    ap.add_argument("--width", type=int, default=256, help="image width (height: 3/4 of it)")
    ap.add_argument("--exposure", type=float, default=0.0, help="PNG exposure in stops")
    ap.add_argument("-o", "--output", type=Path, default=REPO / "out" / "relight")
    args = ap.parse_args()
    args.output.mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    scene = polylight.Scene.load(args.scene)
    if args.scene.name == "blocker.toml":
        scene.set_camera(**CAMERA, width=args.width, height=args.width * 3 // 4)
    print(f"{scene.path}: {scene.num_vertices} vertices, {scene.num_triangles} triangles, "
          f"{scene.width}×{scene.height} pixels, {scene.threads} threads")
    for note in scene.material_notes:
        print("  material", note)

    # Visibility of every vertex (cube maps → BSPVTs), written beside the scene
    # as polylight precompute would; a second run loads it.
    pre = scene.precompute()
    how = "loaded" if pre["cached"] else f"computed in {pre['seconds']:.2f} s"
    print(f"visibility of {pre['points']} points {how} ({pre['cache']})")

    base = scene.lights[0]["vertices"]
    radiance = scene.lights[0]["radiance"]
    times = []  # (primary rays, light step, view step, image) seconds per frame
    frames = []
    for k in range(args.frames):
        scene.set_light(0, light_at(2.0 * math.pi * k / args.frames, base), radiance)
        stats = scene.frame("bspvt", args.order)  # light step + view step
        t = time.perf_counter()
        image = scene.image()  # (H, W, 4): linear RGB + alpha
        image_s = time.perf_counter() - t
        times.append((stats.primary_s, stats.light_s, stats.view_s, image_s))
        frames.append(tonemap(image, args.exposure))
        plt.imsave(args.output / f"frame_{k:02d}.png", frames[-1])
    print(f"{args.frames} frames (bspvt, n = {args.order}) → {args.output}/frame_*.png")

    # All frames on one contact sheet, 6 per row, in order.
    cols = min(6, args.frames)
    rows = -(-args.frames // cols)
    blank = np.zeros_like(frames[0])
    grid = [frames[r * cols:(r + 1) * cols] + [blank] * (cols - len(frames[r * cols:(r + 1) * cols]))
            for r in range(rows)]
    plt.imsave(args.output / "frames.png", np.vstack([np.hstack(row) for row in grid]))

    # Per frame: light step, view step and image formation. The primary rays
    # are traced once per camera (frame 0 here): reported in the title.
    ms = 1e3 * np.array(times)
    fig, ax = plt.subplots(figsize=(7, 3.5), dpi=100)
    x = np.arange(args.frames)
    bottom = np.zeros(args.frames)
    for j, label in enumerate(["light step", "view step", "image formation"], start=1):
        ax.bar(x, ms[:, j], bottom=bottom, label=label)
        bottom += ms[:, j]
    ax.set_xlabel("frame (light position)")
    ax.set_ylabel("time (ms)")
    ax.set_title(f"{scene.path.name}, {scene.width}×{scene.height}: bspvt, n = {args.order}, "
                 f"{scene.num_points} points, {scene.threads} threads\n"
                 f"(plus {ms[0, 0]:.1f} ms of primary rays in frame 0, once per camera)", fontsize=10)
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.output / "frame_times.png")
    print(f"frame times: median {np.median(ms[:, 1:].sum(axis=1)):.2f} ms, primary rays {ms[0, 0]:.1f} ms once "
          f"→ {args.output / 'frame_times.png'}")
    print(f"total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
