"""Float64 reference of kernels/slic.cl: SLIC with the thesis's Eq. 5.1.

Written plainly, pixel by pixel and centre by centre; colours on the 0-1
scale (the distance's colour weight turns them into 0-255 units).
"""

from __future__ import annotations

import numpy as np


def cell_of(index: int, cells: int, size: int) -> int:
    return index * cells // size


def distance(colour, centre, row: int, col: int, colour_weight: float,
             spatial_weight: float, summed: bool = False) -> float:
    """With `summed`, Eq. 5.1: D = d_rgb + (m / S) d_xy; else Achanta et al.'s
    sqrt(d_rgb^2 + ((m / S) d_xy)^2)."""
    colours = len(centre) - 2
    d_colour = np.sqrt(np.sum((np.asarray(colour[:colours], np.float64)
                               - np.asarray(centre[2:], np.float64)) ** 2))
    d_xy = np.hypot(row - centre[0], col - centre[1])
    if summed:
        return colour_weight * d_colour + spatial_weight * d_xy
    return np.hypot(colour_weight * d_colour, spatial_weight * d_xy)


def candidates(row: int, col: int, rows: int, cols: int, cells) -> list[int]:
    """Centres of the 3 x 3 grid cells around the pixel's, in the kernel's order."""
    home_r, home_c = cell_of(row, cells[0], rows), cell_of(col, cells[1], cols)
    found = []
    for cr in range(max(home_r - 1, 0), min(home_r + 1, cells[0] - 1) + 1):
        for cc in range(max(home_c - 1, 0), min(home_c + 1, cells[1] - 1) + 1):
            found.append(cr * cells[1] + cc)
    return found


def assign(colour, centres, cells, colour_weight, spatial_weight, summed=False):
    """Label of every pixel: the nearest candidate centre, the first of equals."""
    rows, cols = colour.shape[:2]
    labels = np.empty((rows, cols), np.int64)
    for row in range(rows):
        for col in range(cols):
            best, label = np.inf, -1
            for k in candidates(row, col, rows, cols, cells):
                d = distance(colour[row, col], centres[k], row, col, colour_weight,
                             spatial_weight, summed)
                if d < best:
                    best, label = d, k
            labels[row, col] = label
    return labels


def update(colour, labels, centres):
    """Every centre at its members' centroid (position and colour); a centre
    with no members stays."""
    colours = centres.shape[1] - 2
    moved = np.array(centres, np.float64)
    rows, cols = labels.shape
    yy, xx = np.mgrid[:rows, :cols]
    for k in range(len(centres)):
        member = labels == k
        if member.any():
            moved[k, 0] = yy[member].mean()
            moved[k, 1] = xx[member].mean()
            moved[k, 2:] = colour[member][:, :colours].mean(axis=0)
    return moved


def slic(colour, centres, cells, colour_weight, spatial_weight, iterations, summed=False):
    """`iterations` rounds of assign + update, then the final assignment."""
    centres = np.array(centres, np.float64)
    for _ in range(iterations):
        centres = update(colour, assign(colour, centres, cells, colour_weight, spatial_weight,
                                        summed), centres)
    return assign(colour, centres, cells, colour_weight, spatial_weight, summed)


def connected_regions(labels, min_size):
    """Every 4-connected piece its own region; then, repeatedly, each piece below
    `min_size` px joins its neighbour of the largest size (of equal sizes the one
    whose first pixel comes first) when that neighbour is larger, or equal in size
    and first; numbered in the raster order of the first pixels."""
    rows, cols = labels.shape
    pieces = -np.ones((rows, cols), np.int64)
    count = 0
    for r in range(rows):                     # flood fill, raster order
        for c in range(cols):
            if pieces[r, c] >= 0:
                continue
            stack = [(r, c)]
            pieces[r, c] = count
            while stack:
                y, x = stack.pop()
                for ny, nx in ((y - 1, x), (y + 1, x), (y, x - 1), (y, x + 1)):
                    if (0 <= ny < rows and 0 <= nx < cols and pieces[ny, nx] < 0
                            and labels[ny, nx] == labels[y, x]):
                        pieces[ny, nx] = count
                        stack.append((ny, nx))
            count += 1
    while True:
        ids = sorted(set(pieces.ravel().tolist()))
        size = {i: int(np.sum(pieces == i)) for i in ids}
        first = {i: int(np.flatnonzero(pieces.ravel() == i)[0]) for i in ids}
        key = {i: (size[i], -first[i]) for i in ids}
        neighbours = {i: set() for i in ids}
        for a, b in ((pieces[:, :-1], pieces[:, 1:]), (pieces[:-1, :], pieces[1:, :])):
            for p, q in zip(a.ravel(), b.ravel()):
                if p != q:
                    neighbours[int(p)].add(int(q))
                    neighbours[int(q)].add(int(p))
        target = {}
        for i in ids:
            if size[i] < min_size and neighbours[i]:
                best = max(neighbours[i], key=lambda j: key[j])
                if key[best] > key[i]:
                    target[i] = best
        if not target:
            break
        def end(i):
            while i in target:
                i = target[i]
            return i
        pieces = np.vectorize(end)(pieces)
    order = {}
    for value in pieces.ravel():
        order.setdefault(int(value), len(order))
    return np.vectorize(order.get)(pieces)
