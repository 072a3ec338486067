"""Issue 6: reconstruction under an edge-preserving gradient prior with the data constraint.

    python tools/prior_tradeoff.py [--out DIR] [--quick]

For scikit-image's astronaut, chelsea and coffee at U = 8, measured as
tools/migrate_plus_examples.py and tools/quality.py measure them:
  original = sc.photo(name, 8, None); source = sc.to_uint8(sc.area_downsample(original, 8))
  PSNR(result, original), PSNR(area_downsample(result, 8), source), grad p99 ratio,
every result clipped to [0, 1] first.  y below is source / 255, A the 8 x 8
block mean (area_downsample), R the block replication (A's right inverse).

Constraint.  A A^T = I / 64 (A^T y = R y / 64), so the orthogonal projection
onto {x : A x = y} is  x + A^T (A A^T)^-1 (y - A x) = x + R (y - A x):
add the block residual replicated over its block.  B = R A (block mean,
replicated) is the orthogonal projector onto A's row space; I - B onto its
null space, the moves that keep A x.

Priors (per RGB channel, or "Y": on BT.601 luma only with migrate's Cb/Cr;
a final exact projection per RGB channel then fixes the chroma's block means):
  TV     isotropic total variation sum |grad x| (forward differences,
         Neumann edge), by Chambolle-Pock (2011) primal-dual, theta = 1,
         tau * sigma * 8 = 0.99.  "= y": G = indicator of {A x = y}, prox =
         the projection above, minimised from migrate's and from bicubic's
         output, recorded after n iterations (tau 0.01: a small primal
         step, so that the path from the start is monotone in TV; on chelsea
         TV is 4180 at 300 iterations, 4178 at 1000, 4179 with tau 0.05).  "lambda" (tau 0.05):
         G = lambda/2 ||B x - R y||^2 (a per-output-pixel penalty), whose prox is
         v + c / (1 + c) R (y - A v), c = tau * lambda.
  HL p   hyper-Laplacian sum (|grad x|^2 + eps^2)^(p/2), p in {0.5, 0.8},
         subject to A x = y, by IRLS: weights w = (|grad x|^2 + eps^2)^((p-2)/2)
         (per channel), then min sum w |grad x|^2 over x + null(A) by
         projected conjugate gradients (a majorise-minimise descent).
  GPP s  a gradient-profile-prior style step (after Sun, Xu and Shum 2008):
         target field G = grad(m) * (|grad m| / local mean of |grad m|)^s
         (m = migrate; steep edge pixels gain, their flanks lose, so each
         edge profile narrows), then min ||grad x - G||^2 + beta ||x - m||^2
         subject to A x = y by projected conjugate gradients.
A measurement for docs/BENCHMARKS.md, not a method.  Writes DIR/results.md and
DIR/crop.png (astronaut crop: original | migrate | HL p 0.8 RGB after one
IRLS round | TV converged | the setting with the best smallest ratio at >=
bicubic's PSNR on all three photos).  The grid ratio (mean luminance step across
the 8 x 8 block boundaries over the mean elsewhere) counts the blocking that
these priors make under the box constraint.  --quick runs a
few rows only (for a smoke test).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy import ndimage

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _scenes as sc  # noqa: E402

S = 8


# ------------------------------------------------------------ the constraint

def area_down(x, s=S):
    """Block mean (sc.area_downsample for whole blocks, by reshape: faster in loops)."""
    h, w = x.shape[:2]
    return x.reshape(h // s, s, w // s, s, *x.shape[2:]).mean(axis=(1, 3))


def replicate(r, s=S):
    return np.repeat(np.repeat(r, s, axis=0), s, axis=1)


def project(x, y, s=S):
    """Orthogonal projection onto {x : area_down(x) = y}."""
    return x + replicate(y - area_down(x, s), s)


def null_part(x, s=S):
    """(I - B) x: the part of x that area_down does not see."""
    return x - replicate(area_down(x, s), s)


# ------------------------------------------------------------ differences

def grad(x):
    """Forward differences, zero across the last row / column: (gy, gx)."""
    gy = np.zeros_like(x)
    gx = np.zeros_like(x)
    gy[:-1] = x[1:] - x[:-1]
    gx[:, :-1] = x[:, 1:] - x[:, :-1]
    return gy, gx


def div(py, px):
    """-grad^T (the adjoint pair of grad above)."""
    d = np.zeros_like(py)
    d[:-1] += py[:-1]
    d[1:] -= py[:-1]
    d[:, :-1] += px[:, :-1]
    d[:, 1:] -= px[:, :-1]
    return d


def tv(x):
    gy, gx = grad(x)
    return float(np.sqrt(gy ** 2 + gx ** 2).sum())


# ------------------------------------------------------------ TV: Chambolle-Pock

def tv_chambolle_pock(x0, y, iters, lam=None, tau=0.01, record=()):
    """min TV(x) s.t. area_down(x) = y (lam None) or + lam/2 ||B x - R y||^2.

    Returns {n: x after n iterations} for n in record (and iters)."""
    sigma = 0.99 / (8 * tau)
    x = project(x0, y) if lam is None else x0.copy()
    xbar = x.copy()
    py = np.zeros_like(x)
    px = np.zeros_like(x)
    c = None if lam is None else tau * lam
    out = {}
    wanted = set(record) | {iters}
    for n in range(1, iters + 1):
        gy, gx = grad(xbar)
        py += sigma * gy
        px += sigma * gx
        norm = np.maximum(1.0, np.sqrt(py ** 2 + px ** 2))
        py /= norm
        px /= norm
        v = x + tau * div(py, px)
        if c is None:
            new = project(v, y)
        else:
            new = v + (c / (1 + c)) * replicate(y - area_down(v))
        xbar = 2 * new - x
        x = new
        if n in wanted:
            out[n] = x.copy()
    return out


# ------------------------------------------------------------ projected CG

def projected_cg(apply_h, x, b, iters):
    """Descend 1/2 z^T H z - b^T z over z = x + d, d in null(A), by CG (from d = 0)."""
    r = null_part(b - apply_h(x))
    p = r.copy()
    rr = float((r * r).sum())
    for _ in range(iters):
        if rr <= 1e-30:
            break
        hp = null_part(apply_h(p))
        alpha = rr / float((p * hp).sum())
        x = x + alpha * p
        r = r - alpha * hp
        rr_new = float((r * r).sum())
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x


def hyper_laplacian(x0, y, p, outer=15, inner=20, eps=0.01, record=()):
    """IRLS for sum (|grad x|^2 + eps^2)^(p/2) s.t. area_down(x) = y."""
    x = project(x0, y)
    out = {}
    for k in range(1, outer + 1):
        gy, gx = grad(x)
        w = (gy ** 2 + gx ** 2 + eps ** 2) ** ((p - 2) / 2)

        def apply_h(v, w=w):
            vy, vx = grad(v)
            return -div(w * vy, w * vx)
        x = projected_cg(apply_h, x, np.zeros_like(x), inner)
        if k in record or k == outer:
            out[k] = x.copy()
    return out


def hl_energy(x, p, eps=0.01):
    gy, gx = grad(x)
    return float(((gy ** 2 + gx ** 2 + eps ** 2) ** (p / 2)).sum())


def gradient_profile(m, y, strength, beta=0.05, window=5, iters=60):
    """Sun et al.-style: sharpen migrate's gradient field, then reintegrate under A x = y."""
    gy, gx = grad(m)
    mag = np.sqrt(gy ** 2 + gx ** 2)
    size = (window, window) + (1,) * (m.ndim - 2)
    local = ndimage.uniform_filter(mag, size) + 1e-4
    gain = (mag / local) ** strength
    ty, tx = gain * gy, gain * gx
    b = -div(ty, tx) + beta * m

    def apply_h(v):
        vy, vx = grad(v)
        return -div(vy, vx) + beta * v
    return projected_cg(apply_h, project(m, y), b, iters)


# ------------------------------------------------------------ colour

def rgb_to_y(rgb):
    return 0.299 * rgb[..., 0] + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 2]


def with_luma(y_new, rgb):
    """rgb with its BT.601 luma replaced (Cb, Cr kept): add the luma change to every channel."""
    return rgb + (y_new - rgb_to_y(rgb))[..., None]


# ------------------------------------------------------------ driver

def grid_ratio(image, s=S):
    """Mean |luminance step| across the s x s block boundaries over the mean elsewhere
    (about 1 for a picture that does not know the grid; > 1: blocking)."""
    lum = sc.luminance(np.clip(image, 0, 1))
    dy = np.abs(np.diff(lum, axis=0))
    dx = np.abs(np.diff(lum, axis=1))
    on_y = (np.arange(dy.shape[0]) % s) == s - 1
    on_x = (np.arange(dx.shape[1]) % s) == s - 1
    across = np.concatenate([dy[on_y].ravel(), dx[:, on_x].ravel()])
    inside = np.concatenate([dy[~on_y].ravel(), dx[:, ~on_x].ravel()])
    return float(across.mean() / inside.mean())


def measure(result, original, source_u8):
    """(PSNR, back-projection PSNR, grad p99 ratio, grid ratio) of the clipped result."""
    result = np.clip(result, 0, 1)
    return (sc.psnr(result, original),
            sc.psnr(sc.area_downsample(result, S), sc.as_unit_float(source_u8)),
            sc.gradient_percentile_ratio(result, original, 99), grid_ratio(result))


def settings(quick):
    """Rows, in table order (the functions are called per photo)."""
    if quick:
        return dict(tv_iters=(25, 100), tv_lams=(30.0,), tv_lam_iters=100,
                    hl=((0.8, "RGB"),), hl_outer=(5,), gpp=(0.5,))
    return dict(tv_iters=(10, 25, 50, 100, 300, 1000), tv_lams=(10.0, 30.0, 100.0, 300.0),
                tv_lam_iters=300,
                hl=((0.8, "RGB"), (0.5, "RGB"), (0.8, "Y"), (0.5, "Y")),
                hl_outer=(1, 2, 3, 5, 8, 15, 30), gpp=(0.5, 1.0, 2.0, 3.0))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for results.md and crop.png (default: a temporary folder)")
    parser.add_argument("--quick", action="store_true", help="a few rows only (smoke test)")
    args = parser.parse_args(argv)
    out_dir = args.out or Path(tempfile.mkdtemp(prefix="pixmig-prior-"))
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = settings(args.quick)
    pixmig_cl = sc.import_pixmig()
    rows: dict = {}     # label -> {photo: (psnr, bp, grad)}
    keep: dict = {}     # label -> astronaut result
    goal: dict = {}
    t_start = time.time()

    for name in sc.PHOTOS:
        original = sc.photo(name, S, None)
        source = sc.to_uint8(sc.area_downsample(original, S))
        y = sc.as_unit_float(source)
        mig = sc.as_unit_float(pixmig_cl.upsample(source, S, method="migrate"))
        bic = sc.as_unit_float(pixmig_cl.upsample(source, S, method="bicubic"))

        def add(label, result):
            rows.setdefault(label, {})[name] = measure(result, original, source)
            if name == "astronaut":
                keep[label] = np.clip(result, 0, 1)

        add("original (grid ratio only)", original)
        add("bicubic", bic)
        goal[name] = rows["bicubic"][name][0]
        add("migrate (default)", mig)
        add("migrate, projected", project(mig, y))
        add("bicubic, projected", project(bic, y))

        # TV, exact constraint, per RGB channel, from migrate and from bicubic; luma from migrate
        its = cfg["tv_iters"]
        for init_label, init in (("migrate", mig), ("bicubic", bic)):
            for n, x in tv_chambolle_pock(init, y, max(its), record=its).items():
                add(f"TV RGB = y, from {init_label}, {n} it", x)
        y_luma = rgb_to_y(y)
        for n, x in tv_chambolle_pock(rgb_to_y(mig), y_luma, max(its), record=its).items():
            add(f"TV Y = y, from migrate, {n} it", project(with_luma(x, mig), y))
        # TV, penalty
        for lam in cfg["tv_lams"]:
            n = cfg["tv_lam_iters"]
            x = tv_chambolle_pock(mig, y, n, lam=lam, tau=0.05)[n]
            add(f"TV RGB lambda {lam:g}, from migrate, {cfg['tv_lam_iters']} it", x)
        print(f"{name}: TV done, {time.time() - t_start:.0f} s", flush=True)

        # hyper-Laplacian, exact constraint, from migrate
        outers = cfg["hl_outer"]
        for p, mode in cfg["hl"]:
            if mode == "RGB":
                res = hyper_laplacian(mig, y, p, outer=max(outers), record=outers)
            else:
                res = {k: project(with_luma(v, mig), y) for k, v in
                       hyper_laplacian(rgb_to_y(mig), y_luma, p, outer=max(outers),
                                       record=outers).items()}
            for k, x in res.items():
                add(f"HL p {p:g} {mode} = y, from migrate, {k}x20 it", x)
        print(f"{name}: HL done, {time.time() - t_start:.0f} s", flush=True)

        for strength in cfg["gpp"]:
            add(f"GPP s {strength:g} = y, from migrate", gradient_profile(mig, y, strength))
        print(f"{name} done, {time.time() - t_start:.0f} s", flush=True)

    names = sc.PHOTOS
    lines = ["bicubic PSNR thresholds (pixmig's bicubic): "
             + " / ".join(f"{n} {goal[n]:.4f}" for n in names)
             + ". Cells: PSNR dB / back-projection PSNR dB / grad p99 ratio / grid ratio (mean "
               "luminance step across the 8 x 8 block boundaries over the mean elsewhere; the "
               "original row shows the photo's own); (<bic) = PSNR below "
               "bicubic's; * = both goals met on that photo.", "",
             "| setting | " + " | ".join(names) + " | PSNR >= bic all | ratio >= 0.8 all |",
             "|---|" + "---:|" * (len(names) + 2)]
    for label, per in rows.items():
        cells = []
        for n in names:
            p, b, g, k = per[n]
            mark = (" (<bic)" if p < goal[n] else "") + (" *" if p >= goal[n] and g >= 0.8 else "")
            cells.append(f"{p:.2f}{mark} / {b:.2f} / {g:.3f} / {k:.2f}")
        ok_p = all(per[n][0] >= goal[n] for n in names)
        ok_g = all(per[n][2] >= 0.8 for n in names)
        lines.append(f"| {label} | " + " | ".join(cells)
                     + f" | {'yes' if ok_p else 'no'} | {'yes' if ok_g else 'no'} |")
    prior = [lab for lab in rows if lab.startswith(("TV", "HL", "GPP"))]
    rows.pop("original (grid ratio only)")
    lines += ["", "Best ratio at PSNR >= bicubic's, per photo, over the TV / HL / GPP rows:", "",
              "| photo | bicubic PSNR | best ratio | setting | its PSNR | its BP PSNR |",
              "|---|---:|---:|---|---:|---:|"]
    for n in names:
        cand = [(rows[lab][n][2], lab) for lab in prior if rows[lab][n][0] >= goal[n]]
        if cand:
            g, lab = max(cand)
            lines.append(f"| {n} | {goal[n]:.2f} | {g:.3f} | {lab} | {rows[lab][n][0]:.2f} | "
                         f"{rows[lab][n][1]:.2f} |")
        else:
            lines.append(f"| {n} | {goal[n]:.2f} | - | none at >= bicubic | | |")
    both = [lab for lab in prior
            if all(rows[lab][n][0] >= goal[n] and rows[lab][n][2] >= 0.8 for n in names)]
    allp = [(min(rows[lab][n][2] for n in names), lab) for lab in prior
            if all(rows[lab][n][0] >= goal[n] for n in names)]
    lines += ["", "Single settings meeting both goals on all three photos: "
              + (", ".join(both) if both else "none") + "."]
    best = None
    if allp:
        _, best = max(allp)
        lines.append(f"Best single setting with PSNR >= bicubic on all three (max of the smallest "
                     f"ratio): {best}: ratio "
                     + " / ".join(f"{rows[best][n][2]:.3f}" for n in names)
                     + ", PSNR " + " / ".join(f"{rows[best][n][0]:.2f}" for n in names)
                     + ", BP " + " / ".join(f"{rows[best][n][1]:.2f}" for n in names) + ".")
    lines.append(f"Total {time.time() - t_start:.0f} s.")
    md = "\n".join(lines)
    print(md)
    (out_dir / "results.md").write_text(md + "\n")

    from PIL import Image
    crop_rows = ["migrate (default)", "HL p 0.8 RGB = y, from migrate, 1x20 it",
                 "TV RGB = y, from migrate, 1000 it"] + ([best] if best else [])
    crop_rows = [lab for lab in crop_rows if lab in keep]
    sl = (slice(40, 240), slice(150, 350))
    gap = np.ones((200, 4, 3))
    original = sc.photo("astronaut", S, None)
    parts = [original[sl]]
    for lab in crop_rows:
        parts += [gap, keep[lab][sl]]
    Image.fromarray(sc.to_uint8(np.hstack(parts))).save(out_dir / "crop.png")
    print("crop.png: original | " + " | ".join(crop_rows) + f"; files in {out_dir}")


if __name__ == "__main__":
    main()
