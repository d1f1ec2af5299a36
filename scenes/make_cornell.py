#!/usr/bin/env python3
"""Writes scenes/cornell.obj and scenes/cornell.mtl for scenes/cornell.toml:
the Cornell box as measured by the Cornell Program of Computer Graphics
("Cornell Box Data", https://www.graphics.cornell.edu/online/box/data.html;
millimetres, y up): floor, ceiling, back wall, a red left and a green right
wall, a short and a tall block. As a user's plain OBJ would have it: one quad
per face (two triangles), faces with their own vertices so that the blocks'
edges stay sharp, materials by `usemtl` with their `Kd` in the MTL (the
classic RGB reflectances of the box's spectra). The ceiling is closed (no
hole for the light): the scene's light is a separate polygon just under it.

Each quad is wound so that its normal faces into the room (walls, floor,
ceiling) or out of its block, whatever order the data lists its corners in.
"""
import os

here = os.path.dirname(os.path.abspath(__file__))

ROOM = [
    ("floor", "white", [(552.8, 0, 0), (0, 0, 0), (0, 0, 559.2), (549.6, 0, 559.2)]),
    ("ceiling", "white", [(556.0, 548.8, 0), (556.0, 548.8, 559.2), (0, 548.8, 559.2), (0, 548.8, 0)]),
    ("back", "white", [(549.6, 0, 559.2), (0, 0, 559.2), (0, 548.8, 559.2), (556.0, 548.8, 559.2)]),
    ("right", "green", [(0, 0, 559.2), (0, 0, 0), (0, 548.8, 0), (0, 548.8, 559.2)]),
    ("left", "red", [(552.8, 0, 0), (549.6, 0, 559.2), (556.0, 548.8, 559.2), (556.0, 548.8, 0)]),
]
SHORT_TOP = [(130.0, 165.0, 65.0), (82.0, 165.0, 225.0), (240.0, 165.0, 272.0), (290.0, 165.0, 114.0)]
TALL_TOP = [(423.0, 330.0, 247.0), (265.0, 330.0, 296.0), (314.0, 330.0, 456.0), (472.0, 330.0, 406.0)]
ROOM_CENTRE = (278.0, 274.4, 279.6)
REFLECTANCE = {"white": (0.725, 0.71, 0.68), "red": (0.63, 0.065, 0.05), "green": (0.14, 0.45, 0.091)}


def sub(a, b):
    return tuple(x - y for x, y in zip(a, b))


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def oriented(quad, towards):
    """`quad` wound so that (v1 − v0) × (v2 − v0) points at `towards`."""
    n = cross(sub(quad[1], quad[0]), sub(quad[2], quad[0]))
    centroid = tuple(sum(c) / 4 for c in zip(*quad))
    return quad if dot(n, sub(towards, centroid)) > 0 else quad[::-1]


def block(name, top):
    """The top and four sides of a block standing on the floor."""
    bottom = [(x, 0.0, z) for x, _, z in top]
    centre = tuple(sum(c) / 4 for c in zip(*top))
    centre = (centre[0], top[0][1] / 2, centre[2])
    faces = [(f"{name}_top", top)]
    for k in range(4):
        a, b = k, (k + 1) % 4
        faces.append((f"{name}_side{k}", [bottom[a], bottom[b], top[b], top[a]]))
    # Outward: away from the block's centre, i.e. towards its mirror image.
    out = []
    for n, q in faces:
        centroid = tuple(sum(c) / 4 for c in zip(*q))
        beyond = tuple(2 * c - m for c, m in zip(centroid, centre))
        out.append((n, "white", oriented(q, beyond)))
    return out


def main():
    faces = [(n, m, oriented(q, ROOM_CENTRE)) for n, m, q in ROOM]
    faces += block("short", SHORT_TOP) + block("tall", TALL_TOP)
    lines = ["# The Cornell box (Cornell Box Data, graphics.cornell.edu; mm, y up), written by make_cornell.py",
             "mtllib cornell.mtl"]
    v = 0
    for name, material, quad in faces:
        lines += [f"o {name}", f"usemtl {material}"]
        lines += ["v %.1f %.1f %.1f" % p for p in quad]
        lines += [f"f {v + 1} {v + 2} {v + 3}", f"f {v + 1} {v + 3} {v + 4}"]
        v += 4
    with open(os.path.join(here, "cornell.obj"), "w") as f:
        f.write("\n".join(lines) + "\n")
    mtl = ["# Lambertian reflectances of the Cornell box (make_cornell.py)"]
    for name, kd in REFLECTANCE.items():
        mtl += [f"newmtl {name}", "Kd %.3f %.3f %.3f" % kd, ""]
    with open(os.path.join(here, "cornell.mtl"), "w") as f:
        f.write("\n".join(mtl))


if __name__ == "__main__":
    main()
