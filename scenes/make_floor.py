#!/usr/bin/env python3
"""Writes scenes/floor_grid.obj.gz: a 3 m x 3 m floor at y = 0 facing +y,
tessellated into 120 x 120 cells (2.5 cm) so that per-vertex methods resolve
the shadows on it (a two-triangle floor would interpolate four corner values)."""
import gzip, os

n, s = 120, 1.5
out = ["# %d x %d-cell floor, %g m on a side, y = 0, normal +y (make_floor.py)" % (n, n, 2 * s)]
for j in range(n + 1):
    for i in range(n + 1):
        out.append("v %.6g 0 %.6g" % (-s + 2 * s * i / n, -s + 2 * s * j / n))
out.append("vn 0 1 0")
idx = lambda i, j: j * (n + 1) + i + 1
for j in range(n):
    for i in range(n):
        a, b, c, d = idx(i, j), idx(i, j + 1), idx(i + 1, j + 1), idx(i + 1, j)
        out.append("f %d//1 %d//1 %d//1" % (a, b, c))
        out.append("f %d//1 %d//1 %d//1" % (a, c, d))
path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "floor_grid.obj.gz")
with gzip.GzipFile(path, "wb", mtime=0) as f:
    f.write(("\n".join(out) + "\n").encode())
