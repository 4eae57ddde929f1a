#!/usr/bin/env python3
"""Per-part vertex displacement between an input OBJ and its offset (same
vertex order, as `wnoffset offset --no-prepare` writes it): for each part of a
.partid sidecar (one id per face), the max and median displacement length.
Usage: scripts/part_displacements.py INPUT.obj INPUT.partid OUTPUT.obj"""
import math
import sys


def read_obj(path):
    verts, faces = [], []
    with open(path) as f:
        for line in f:
            t = line.split()
            if not t:
                continue
            if t[0] == "v":
                verts.append(tuple(float(x) for x in t[1:4]))
            elif t[0] == "f":
                faces.append([int(x.split("/")[0]) - 1 for x in t[1:]])
    return verts, faces


def main():
    inp, partid, out = sys.argv[1:4]
    vin, fin = read_obj(inp)
    vout, _ = read_obj(out)
    if len(vin) != len(vout):
        sys.exit(f"vertex counts differ: {len(vin)} vs {len(vout)} (prepared output?)")
    parts = [int(line) for line in open(partid) if line.strip()]
    if len(parts) != len(fin):
        sys.exit(f"{len(parts)} part ids for {len(fin)} faces")
    by_part = {}
    for face, p in zip(fin, parts):
        by_part.setdefault(p, set()).update(face)
    print("part  vertices  max displacement  median displacement")
    for p in sorted(by_part):
        d = sorted(math.dist(vin[v], vout[v]) for v in by_part[p])
        print(f"{p:4d}  {len(d):8d}  {d[-1]:16.6e}  {d[len(d) // 2]:19.6e}")


main()
