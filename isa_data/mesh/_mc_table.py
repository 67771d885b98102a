"""Marching-cubes triangle table for 0/1 fields, generated (not typed in) with a fixed tie rule.

For a binary field every surface vertex is the midpoint of a lattice edge whose ends
differ. On each cube face the crossing edges are joined by segments; on an ambiguous
face (phase on one diagonal) the rule is the one the 6-connected labelling of voids
implies: phase corners touching only diagonally are separated (each gets its own
segment). A face's segments depend on its four corners only, so the two cubes sharing
a face agree on them, and orienting every segment by the side its phase corners lie on
makes the two cubes traverse it in opposite directions: the surface is closed and
consistently oriented by construction. In each cube the directed segments chain into
cycles (polygons); each is triangulated as a fan from an apex chosen so that no fan
diagonal lies on a cube face (a diagonal there could be shared with the neighbouring
cube's fan and make an edge with four triangles). The apex always exists (checked at
import). Orientation: counter-clockwise seen from outside the phase, in (x, y, z).

Corner c of a cube is at offset (c & 1, c >> 1 & 1, c >> 2 & 1) in (x, y, z).
"""

from __future__ import annotations

import numpy as np

CORNERS = np.array([[(i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], dtype=np.int64)


def _edges() -> list[tuple[int, int, int]]:
    out = []
    for a in range(8):
        for axis in range(3):
            if not (a >> axis) & 1:
                out.append((a, a | (1 << axis), axis))
    return out


EDGES = _edges()  # (corner at the low end, corner at the high end, axis 0=x 1=y 2=z)
_EDGE_OF = {frozenset((a, b)): k for k, (a, b, _) in enumerate(EDGES)}
_MID = np.array([(CORNERS[a] + CORNERS[b]) / 2 for a, b, _ in EDGES])


def _faces() -> list[tuple[int, int, list[int]]]:
    out = []
    for axis in range(3):
        for side in (0, 1):
            cs = [i for i in range(8) if CORNERS[i][axis] == side]
            o = [k for k in range(3) if k != axis]
            cs.sort(key=lambda i, o=o: np.arctan2(CORNERS[i][o[1]] - 0.5, CORNERS[i][o[0]] - 0.5))
            out.append((axis, side, cs))
    return out


_FACES = _faces()


def _edge_faces(e: int) -> set[tuple[int, int]]:
    a, _, axis = EDGES[e]
    return {(k, int(CORNERS[a][k])) for k in range(3) if k != axis}


def _cycles(case: int) -> list[list[int]]:
    inside = [(case >> i) & 1 for i in range(8)]
    nxt: dict[int, int] = {}
    for axis, side, cyc in _FACES:
        normal = np.zeros(3)
        normal[axis] = 1.0 if side else -1.0
        cross = [
            _EDGE_OF[frozenset((cyc[k], cyc[(k + 1) % 4]))]
            for k in range(4)
            if inside[cyc[k]] != inside[cyc[(k + 1) % 4]]
        ]
        if not cross:
            continue
        phase = [c for c in cyc if inside[c]]
        if len(cross) == 2:
            pairs = [(cross[0], cross[1], CORNERS[phase].mean(axis=0))]
        else:  # ambiguous face: cut each phase corner off on its own
            pairs = []
            for c in phase:
                inc = [_EDGE_OF[frozenset((c, d))] for d in cyc if frozenset((c, d)) in _EDGE_OF]
                pairs.append((inc[0], inc[1], CORNERS[c].astype(float)))
        for p, q, towards_phase in pairs:
            if np.dot(np.cross(_MID[q] - _MID[p], normal), towards_phase - _MID[p]) < 0:
                p, q = q, p
            if p in nxt:
                raise AssertionError(f"case {case}: edge {p} starts two segments")
            nxt[p] = q
    cycles, seen = [], set()
    for start in nxt:
        if start in seen:
            continue
        cyc, v = [start], nxt[start]
        seen.add(start)
        while v != start:
            cyc.append(v)
            seen.add(v)
            v = nxt[v]
        cycles.append(cyc)
    return cycles


def _build() -> tuple[np.ndarray, np.ndarray]:
    tri = np.zeros((256, 8, 3), dtype=np.int64)
    count = np.zeros(256, dtype=np.int64)
    for case in range(1, 255):
        out: list[tuple[int, int, int]] = []
        for cyc in _cycles(case):
            n = len(cyc)
            for apex in range(n):
                r = cyc[apex:] + cyc[:apex]
                if all(not (_edge_faces(r[0]) & _edge_faces(r[i])) for i in range(2, n - 1)):
                    break
            else:  # pragma: no cover - checked at import
                raise AssertionError(f"case {case}: no fan apex off the cube faces")
            out += [(r[0], r[i], r[i + 1]) for i in range(1, n - 1)]
        count[case] = len(out)
        tri[case, : len(out)] = out
    return tri, count


#: TRIANGLES[case, t] = three edge numbers of triangle t; COUNT[case] triangles per case.
TRIANGLES, COUNT = _build()
EDGE_CORNER = np.array([a for a, _, _ in EDGES], dtype=np.int64)
EDGE_AXIS = np.array([axis for _, _, axis in EDGES], dtype=np.int64)
