#!/usr/bin/env python3
"""Writes scenes/blocker_floor.obj and scenes/blocker_square.obj for
scenes/blocker.toml: a 2 m x 2 m floor at y = 0 facing +y, tessellated into
16 x 16 cells so that per-vertex methods resolve the shadow, and a 0.6 m
square blocker at y = 0.5 (normal +y) that casts it."""
import os

here = os.path.dirname(os.path.abspath(__file__))


def grid(path, n, half, y, comment):
    out = ["# " + comment + " (make_blocker.py)"]
    for j in range(n + 1):
        for i in range(n + 1):
            out.append("v %.6g %.6g %.6g" % (-half + 2 * half * i / n, y, -half + 2 * half * j / n))
    out.append("vn 0 1 0")
    idx = lambda i, j: j * (n + 1) + i + 1
    for j in range(n):
        for i in range(n):
            a, b, c, d = idx(i, j), idx(i, j + 1), idx(i + 1, j + 1), idx(i + 1, j)
            out.append("f %d//1 %d//1 %d//1" % (a, b, c))
            out.append("f %d//1 %d//1 %d//1" % (a, c, d))
    with open(os.path.join(here, path), "w") as f:
        f.write("\n".join(out) + "\n")


grid("blocker_floor.obj", 16, 1.0, 0.0, "16 x 16-cell floor, 2 m on a side, y = 0, normal +y")
grid("blocker_square.obj", 2, 0.3, 0.5, "0.6 m square blocker at y = 0.5, normal +y")
