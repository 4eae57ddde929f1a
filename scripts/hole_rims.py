#!/usr/bin/env python3
"""The dihedral deviation a mesh on the exact offset would have at the rims of
round through holes, against what an offset shows there (README, "The
prepared exports offset").

usage: hole_rims.py PREPARED.obj DIHEDRAL.csv RADIUS DISTANCE Z_TOP Z_BOTTOM

PREPARED.obj is the offset's input (as `wnoffset prepare` wrote it),
DIHEDRAL.csv what `wnoffset check PREPARED.obj OUT.obj --dihedral-csv` wrote
for the offset OUT.obj. The holes are vertical cylinders of RADIUS from
Z_BOTTOM to Z_TOP, offset outward by DISTANCE (the hole shrinks to RADIUS -
DISTANCE). For each rim edge, both faces beside it are moved onto the exact
offset: the hole's vertices radially to RADIUS - DISTANCE at their angle,
the planes' vertices by DISTANCE along their normal, and the wall's heights
either kept (the rims moved) or stretched over the longer wall. Prints the
mean deviation from the input's angle of those two meshes and of the
offset's own edges.
"""
import csv
import math
import sys
from collections import defaultdict


def read_obj(path):
    verts, faces = [], []
    for line in open(path):
        if line.startswith("v "):
            verts.append(tuple(map(float, line.split()[1:4])))
        elif line.startswith("f "):
            faces.append(tuple(int(t.split("/")[0]) - 1 for t in line.split()[1:4]))
    return verts, faces


def normal(a, b, c):
    u = [b[i] - a[i] for i in range(3)]
    v = [c[i] - a[i] for i in range(3)]
    n = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
    length = math.sqrt(sum(x * x for x in n))
    return tuple(x / length for x in n)


def angle(pos, faces, f, g):
    nf = normal(*[pos[i] for i in faces[f]])
    ng = normal(*[pos[i] for i in faces[g]])
    return math.degrees(math.acos(max(-1.0, min(1.0, sum(x * y for x, y in zip(nf, ng))))))


def centres(points, radius):
    """Clusters the rim points by hole and fits each hole's axis: from the
    points' mean, the centre moves along the mean radial error of the points
    within 5% of the radius (a fixed-point iteration, 50 rounds)."""
    groups = []
    for p in points:
        for g in groups:
            if math.hypot(p[0] - g[0][0], p[1] - g[0][1]) < 2.5 * radius:
                g.append(p)
                break
        else:
            groups.append([p])
    out = []
    for g in groups:
        cx = sum(p[0] for p in g) / len(g)
        cy = sum(p[1] for p in g) / len(g)
        for _ in range(50):
            on = [p for p in g if abs(math.hypot(p[0] - cx, p[1] - cy) - radius) < 0.05 * radius] or g
            # Move the centre so that the points' mean radius error vanishes.
            dx = sum((math.hypot(p[0] - cx, p[1] - cy) - radius) * (p[0] - cx) / max(math.hypot(p[0] - cx, p[1] - cy), 1e-12) for p in on) / len(on)
            dy = sum((math.hypot(p[0] - cx, p[1] - cy) - radius) * (p[1] - cy) / max(math.hypot(p[0] - cx, p[1] - cy), 1e-12) for p in on) / len(on)
            cx, cy = cx + dx, cy + dy
        out.append((cx, cy))
    return out


def main():
    prepared, dihedral = sys.argv[1], sys.argv[2]
    radius, d, z_top, z_bottom = map(float, sys.argv[3:7])
    verts, faces = read_obj(prepared)
    edge_faces = defaultdict(list)
    for fi, f in enumerate(faces):
        for k in range(3):
            edge_faces[tuple(sorted((f[k], f[(k + 1) % 3])))].append(fi)
    rows = [r for r in csv.DictReader(open(dihedral)) if float(r["z"]) in (z_top, z_bottom)]
    tol = 1e-6 * radius
    rim_points = [verts[int(r["a"])] for r in rows]
    axes = centres(rim_points, radius)
    radius_of = lambda p, c: math.hypot(p[0] - c[0], p[1] - c[1])
    results = defaultdict(list)
    for r in rows:
        a, b = int(r["a"]), int(r["b"])
        c = min(axes, key=lambda c: radius_of(verts[a], c))
        if any(abs(radius_of(verts[v], c) - radius) > 1e-4 * radius for v in (a, b)):
            continue
        fs = edge_faces[tuple(sorted((a, b)))]
        if len(fs) != 2:
            continue
        corners = set(faces[fs[0]]) | set(faces[fs[1]])
        before = {v: verts[v] for v in corners}
        for mode in ("heights kept", "heights stretched"):
            moved = {}
            for v in corners:
                x, y, z = verts[v]
                rr = radius_of(verts[v], c)
                on_wall = abs(rr - radius) < 1e-4 * radius and z_bottom - tol <= z <= z_top + tol
                if on_wall:
                    s = (rr - d) / rr
                    x, y = c[0] + (x - c[0]) * s, c[1] + (y - c[1]) * s
                    if mode == "heights kept":
                        z = z + d if abs(z - z_top) < tol else (z - d if abs(z - z_bottom) < tol else z)
                    else:
                        z = z_bottom - d + (z - z_bottom) * (z_top - z_bottom + 2 * d) / (z_top - z_bottom)
                else:
                    z = z + d if z >= z_top - tol else z - d
                moved[v] = (x, y, z)
            results[mode].append(abs(angle(moved, faces, *fs) - angle(before, faces, *fs)))
        results["the offset"].append(float(r["deviation"]))
        results["input vs 90 deg"].append(abs(abs(float(r["angle_in"])) - 90.0))
    print(f"{len(axes)} holes")
    for k, v in results.items():
        v = sorted(v)
        print(f"{k:<18} {len(v)} rim edges, deviation mean {sum(v) / len(v):.3f}, median {v[len(v) // 2]:.3f}")


if __name__ == "__main__":
    main()
