"""Float64 reference of kernels/forces.cl (relax_step).

One step, node by node (positions (x, y) in output pixels, node (i, j) rests
at home = ((j + 0.5) U - 0.5, (i + 0.5) U - 0.5)):

1. Pinned: a node in the outer `pinned` rings goes home with velocity 0.
2. Each incident spring a->b (a the left/upper end) with parameters
   (rest, k, damping, rank) and edge tangent t, e = b - a, L = |e|, d = e / L
   (no force at all if L <= 1e-12), pulls a with
       k (L - rest) d
   plus, if angular != 0 and the spring is closer to the tangent than to the
   gradient (|t.e| > |t x e|), the angular force
       angular * delta * n,   n = (-d.y, d.x),
   delta in (-pi/4, pi/4) the signed angle of the (directionless) spring from
   t, i.e. atan2(t x e, t.e) with both flipped when t.e < 0.  The force on b
   is the exact negative.
   With an `anchor` (tests/reference/subpixel.py), F += b - A p.
   With a `home_pull` k (tests/reference/freedom.py), F -= k (p - home).
3. damping mu = max of the incident springs' damping (0 without springs).
4. Tether: if |p - home| = D > tether_radius, F -= tether (D - R) / D (p - home).
5. mass m = max(sum of incident stiffness, 1e-3) if mass_from_springs else 1.
   v' = v + dt / m (F - mu v); step = dt v', shortened to max_step.
6. q = p + step; if |q - home| > max_offset, q is pulled back onto that
   circle; then q is clamped to the frame [home(0, 0), home(rows-1, cols-1)];
   border columns keep x = home.x, border rows keep y = home.y.
7. velocity_out = (q - p) / dt, the move actually made.
"""

from __future__ import annotations

import math

import numpy as np


def homes(rows: int, cols: int, spacing: float) -> np.ndarray:
    """Rest position (x, y) of every node, (rows, cols, 2) float64."""
    out = np.empty((rows, cols, 2))
    out[..., 0] = (np.arange(cols)[None, :] + 0.5) * spacing - 0.5
    out[..., 1] = (np.arange(rows)[:, None] + 0.5) * spacing - 0.5
    return out


def spring_force_on_a(a, b, params, tangent, angular,
                      along_gradient=False) -> tuple[float, float]:
    """Force (fx, fy) on end `a` of spring a->b (stretch plus gated angular term;
    with `along_gradient`, Eq. 4.6 as written: on every spring, along the gradient)."""
    ex, ey = float(b[0]) - float(a[0]), float(b[1]) - float(a[1])
    length = math.hypot(ex, ey)
    if length <= 1e-12:
        return 0.0, 0.0
    dx, dy = ex / length, ey / length
    rest, stiffness = float(params[0]), float(params[1])
    fx = stiffness * (length - rest) * dx
    fy = stiffness * (length - rest) * dy
    tx, ty = float(tangent[0]), float(tangent[1])
    along = tx * ex + ty * ey          # |t| |e| cos(angle)
    across = tx * ey - ty * ex         # |t| |e| sin(angle)
    folded = along < 0
    if folded:                         # the spring has no direction
        along, across = -along, -across
    if along_gradient:
        if angular != 0 and (along != 0 or across != 0):
            delta = math.atan2(across, along)
            gx, gy = -ty, tx                   # the gradient's unit vector, turning as
            if folded:                         # the normal n = (-d.y, d.x): G.n = t.e / |e|
                gx, gy = -gx, -gy
            fx += angular * delta * gx
            fy += angular * delta * gy
    elif angular != 0 and along > abs(across):
        delta = math.atan2(across, along)
        # normal n = (-d.y, d.x)
        fx += angular * delta * -dy
        fy += angular * delta * dx
    return fx, fy


def relax_step(position, velocity, params_h, params_v, tangent_h, tangent_v,
               settings: dict, anchor=None, home_pull=None):
    """One step; returns (position_out, velocity_out), float64 (rows, cols, 2).

    `anchor`: optional (rows, cols, 8) sub-pixel edge anchors (A.xx, A.xy, A.yy,
    b.x, b.y, ...), whose force b - A p joins the spring forces; `home_pull`:
    optional (rows, cols) stiffness of a pull towards home."""
    position = np.asarray(position, np.float64)
    velocity = np.asarray(velocity, np.float64)
    rows, cols, _ = position.shape
    spacing = float(settings["spacing"])
    angular = float(settings.get("angular", 0.0))
    literal = bool(settings.get("angular_along_gradient", False))
    dt = float(settings.get("time_step", 1.0))
    max_step = float(settings.get("max_step", 0.0))
    tether_radius = float(settings.get("tether_radius", 0.0))
    tether = float(settings.get("tether", 0.0))
    max_offset = float(settings.get("max_offset", 0.0))
    pinned = int(settings.get("pinned", 0))
    mass_from_springs = bool(settings.get("mass_from_springs", 0))

    pos = position.tolist()
    vel = velocity.tolist()
    ph, pv = np.asarray(params_h, np.float64).tolist(), np.asarray(params_v, np.float64).tolist()
    th, tv = np.asarray(tangent_h, np.float64).tolist(), np.asarray(tangent_v, np.float64).tolist()
    lo_x, lo_y = 0.5 * spacing - 0.5, 0.5 * spacing - 0.5
    hi_x, hi_y = (cols - 0.5) * spacing - 0.5, (rows - 0.5) * spacing - 0.5
    pos_out = np.empty_like(position)
    vel_out = np.empty_like(position)
    an = None if anchor is None else np.asarray(anchor, np.float64).tolist()
    home_k = None if home_pull is None else np.asarray(home_pull, np.float64).tolist()
    for i in range(rows):
        for j in range(cols):
            hx, hy = (j + 0.5) * spacing - 0.5, (i + 0.5) * spacing - 0.5
            px, py = pos[i][j]
            vx, vy = vel[i][j]
            if i < pinned or j < pinned or i >= rows - pinned or j >= cols - pinned:
                pos_out[i, j] = (hx, hy)
                vel_out[i, j] = (0.0, 0.0)
                continue
            fx = fy = 0.0
            damping, stiffness_sum = 0.0, 0.0
            # (other node, spring params, tangent, this node is end a?)
            incident = []
            if j > 0:
                incident.append((pos[i][j - 1], ph[i][j - 1], th[i][j - 1], False))
            if j + 1 < cols:
                incident.append((pos[i][j + 1], ph[i][j], th[i][j], True))
            if i > 0:
                incident.append((pos[i - 1][j], pv[i - 1][j], tv[i - 1][j], False))
            if i + 1 < rows:
                incident.append((pos[i + 1][j], pv[i][j], tv[i][j], True))
            for other, sp, t, is_a in incident:
                if is_a:
                    gx, gy = spring_force_on_a((px, py), other, sp, t, angular, literal)
                    fx, fy = fx + gx, fy + gy
                else:
                    gx, gy = spring_force_on_a(other, (px, py), sp, t, angular, literal)
                    fx, fy = fx - gx, fy - gy
                damping = max(damping, sp[2])
                stiffness_sum += sp[1]
            if an is not None:
                axx, axy, ayy, bx, by = an[i][j][:5]
                fx += bx - (axx * px + axy * py)
                fy += by - (axy * px + ayy * py)
            if home_k is not None:
                fx -= home_k[i][j] * (px - hx)
                fy -= home_k[i][j] * (py - hy)
            ox, oy = px - hx, py - hy
            dist = math.hypot(ox, oy)
            if dist > tether_radius:
                pull = tether * (dist - tether_radius) / dist
                fx, fy = fx - pull * ox, fy - pull * oy
            mass = max(stiffness_sum, 1e-3) if mass_from_springs else 1.0
            nvx = vx + dt / mass * (fx - damping * vx)
            nvy = vy + dt / mass * (fy - damping * vy)
            sx, sy = dt * nvx, dt * nvy
            step_len = math.hypot(sx, sy)
            if step_len > max_step:
                sx, sy = sx * (max_step / step_len), sy * (max_step / step_len)
            qx, qy = px + sx, py + sy
            ox, oy = qx - hx, qy - hy
            dist = math.hypot(ox, oy)
            if dist > max_offset:
                qx, qy = hx + max_offset / dist * ox, hy + max_offset / dist * oy
            qx, qy = min(max(qx, lo_x), hi_x), min(max(qy, lo_y), hi_y)
            if j == 0 or j == cols - 1:
                qx = hx
            if i == 0 or i == rows - 1:
                qy = hy
            pos_out[i, j] = (qx, qy)
            vel_out[i, j] = ((qx - px) / dt, (qy - py) / dt)
    return pos_out, vel_out


def relax(params_h, params_v, tangent_h, tangent_v, settings: dict, iterations: int,
          position=None, velocity=None, anchor=None, home_pull=None):
    """`iterations` steps from rest (or `position`) and zero (or `velocity`) velocity."""
    rows, cols = np.asarray(params_v).shape[0] + 1, np.asarray(params_h).shape[1] + 1
    if position is None:
        position = homes(rows, cols, settings["spacing"])
    position = np.asarray(position, np.float64)
    velocity = np.zeros_like(position) if velocity is None else np.asarray(velocity, np.float64)
    for _ in range(iterations):
        position, velocity = relax_step(position, velocity, params_h, params_v,
                                        tangent_h, tangent_v, settings, anchor, home_pull)
    return position, velocity


def angular_gate_margin(position, tangent_h, tangent_v, along_gradient=False) -> np.ndarray:
    """Per node, the smallest |(|t.e| - |t x e|)| / |e| over its incident springs
    (with `along_gradient`, the smallest |t.e| / |e|).

    Small values mark nodes where float32 and float64 may disagree on whether
    the (discontinuous) angular term is on; with `along_gradient` (on for every
    spring) on the side of the fold at t.e = 0, where delta jumps by pi.
    """
    position = np.asarray(position, np.float64)
    rows, cols, _ = position.shape
    margin = np.full((rows, cols), np.inf)

    def gate(a, b, t):
        e = b - a
        n = np.hypot(*e)
        if n <= 1e-12 or not np.any(t):
            return np.inf
        if along_gradient:
            return abs(t @ e) / n
        return abs(abs(t @ e) - abs(t[0] * e[1] - t[1] * e[0])) / n

    for i in range(rows):
        for j in range(cols - 1):
            g = gate(position[i, j], position[i, j + 1], np.asarray(tangent_h[i, j], np.float64))
            margin[i, j] = min(margin[i, j], g)
            margin[i, j + 1] = min(margin[i, j + 1], g)
    for i in range(rows - 1):
        for j in range(cols):
            g = gate(position[i, j], position[i + 1, j], np.asarray(tangent_v[i, j], np.float64))
            margin[i, j] = min(margin[i, j], g)
            margin[i + 1, j] = min(margin[i + 1, j], g)
    return margin
