"""Migrate + Freedman-Fattal (2011) local self-example detail, at U = 8.

Measured as tools/quality.py photo_table does:
  original = sc.photo(name, 8, None); source = sc.to_uint8(sc.area_downsample(original, 8))
  PSNR(result, original), PSNR(area_downsample(result, 8), source), grad p99 ratio.
Every result is clipped to [0, 1] before measuring (as the tool's measure()).

Variants (FF always mode Y, patch 5, radius 2, as tools/self_examples_tradeoff.py):
 V1  migrate + g * D,  D = FF(source; 9 steps, gain 1) - bicubic(source)   [+ BP6]
 V1x migrate + g * Dg, Dg = FF(source; 9 steps, gain g) - bicubic          [+ BP6]
 V2  migrate to U0 (2 or 4), then n FF steps (ff_upscale) on its Y to 8x;
     chroma from migrate-8x                                                 [+ BP6]
 V3  FF's first 8 of 9 steps as usual; the last step's low band L replaced
     by migrate-8x's Y (matching still on L vs L0, so the examples are the
     same as FF's): Y = migrate_Y + g * pasted                              [+ BP6]
Run: python tools/migrate_plus_examples.py [--out DIR]   (about 1 min on 2 cores; the
     figures are in docs/BENCHMARKS.md, issue 6; DIR gets results.md, crop.png and
     a cache of the FF results, default a temporary folder)
"""
import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _scenes as sc                       # noqa: E402
import self_examples_tradeoff as ft        # noqa: E402
pixmig_cl = sc.import_pixmig()

S = 8
OUT = CACHE = None  # set by main()
BICUBIC_GOAL = {}   # exact pixmig bicubic PSNR per photo (21.62 / 26.78 / 23.54 rounded)


def cached(key, fn):
    p = CACHE / f"{key}.npy"
    if p.exists():
        return np.load(p)
    r = fn()
    np.save(p, r)
    return r


def ff_step_base(image, rows, cols, base, gain=1.0, radius=2, patch=5):
    """ft.ff_step with the output's low band L replaced by `base` (rows, cols, c):
    the match is ft.ff_step's (L = cubic(I) against L0), the paste goes onto base."""
    plain_l = ft.resize(image, rows, cols)
    full = ft.ff_step(image, rows, cols, gain=1.0, radius=radius, patch=patch)
    pasted = full - plain_l
    return base + gain * pasted


def y_of(rgb):
    return ft.rgb_to_ycc(rgb)


def with_y(y, chroma_src_rgb):
    ycc = ft.rgb_to_ycc(chroma_src_rgb)
    return ft.ycc_to_rgb(np.concatenate([y, ycc[..., 1:]], axis=-1))


def ff_first_steps(src_y, shape, n_steps, upto):
    """ft.ff_upscale's first `upto` of `n_steps` steps (same sizes)."""
    cur = src_y
    for _, (rows, cols) in zip(range(upto), ft.step_sizes(*src_y.shape[:2], shape, n_steps)):
        cur = ft.ff_step(cur, rows, cols)
    return cur


def main(argv=None):
    global OUT, CACHE
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=None,
                        help="folder of results.md, crop.png and the FF cache "
                             "(default: a temporary folder)")
    args = parser.parse_args(argv)
    OUT = args.out or Path(tempfile.mkdtemp(prefix="pixmig-mff-"))
    CACHE = OUT / "cache"
    CACHE.mkdir(parents=True, exist_ok=True)
    rows = {}          # label -> {photo: (psnr, bp, grad)}
    images = {}        # (label, photo) -> result for astronaut crop
    t_start = time.time()

    def add(label, name, result, source, original, keep=False):
        r = np.clip(result, 0, 1)
        rows.setdefault(label, {})[name] = ft.measure(r, original, source)
        if keep and name == "astronaut":
            images[label] = r

    for name in sc.PHOTOS:
        original = sc.photo(name, S, None)
        source = sc.to_uint8(sc.area_downsample(original, S))
        shape = original.shape[:2]
        srcf = sc.as_unit_float(source)
        mig = sc.as_unit_float(pixmig_cl.upsample(source, S))
        bic = ft.bicubic(srcf, shape)
        pbic = sc.as_unit_float(pixmig_cl.upsample(source, S, method="bicubic"))
        add("pixmig bicubic", name, pbic, source, original)
        BICUBIC_GOAL[name] = rows["pixmig bicubic"][name][0]
        add("Keys bicubic (tool)", name, bic, source, original)
        add("migrate", name, mig, source, original, keep=True)
        add("migrate + BP6", name, ft.back_project(mig, source), source, original)
        ff1 = cached(f"{name}_ff_g1", lambda: ft.ff(source, shape, "Y", 1.0, 9))
        ff08 = cached(f"{name}_ff_g0.8", lambda: ft.ff(source, shape, "Y", 0.8, 9))
        add("FF g0.8 + BP6 (tool row, check)", name, ft.back_project(ff08, source), source, original)

        # ---- V1: migrate + g * (FF_g1 - bicubic)
        d1 = ff1 - bic
        for g in (0.25, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0):
            r = mig + g * d1
            add(f"V1 mig + {g:g}*D", name, r, source, original, keep=True)
            add(f"V1 mig + {g:g}*D + BP6", name, ft.back_project(np.clip(r, 0, 1), source),
                source, original, keep=True)
        # ---- V1x: detail from FF run at gain g
        for g in (1.5, 2.0):
            ffg = cached(f"{name}_ff_g{g:g}", lambda: ft.ff(source, shape, "Y", g, 9))
            r = mig + (ffg - bic)
            add(f"V1x mig + (FF_g{g:g} - bic)", name, r, source, original, keep=True)
            add(f"V1x mig + (FF_g{g:g} - bic) + BP6", name,
                ft.back_project(np.clip(r, 0, 1), source), source, original, keep=True)

        # ---- V4: blend  (1 - a) * migrate + a * FF_g1  [+ BP6]
        for a in (0.25, 0.5, 0.75):
            r = (1 - a) * mig + a * ff1
            add(f"V4 (1-{a:g})*mig + {a:g}*FF_g1", name, r, source, original, keep=True)
            add(f"V4 (1-{a:g})*mig + {a:g}*FF_g1 + BP6", name,
                ft.back_project(np.clip(r, 0, 1), source), source, original, keep=True)

        # ---- V2: migrate to U0, then FF steps on Y to 8x, chroma from migrate-8x
        for u0, steps_list in ((4, (1, 2)), (2, (2, 3))):
            gains = (1.0, 1.25, 1.5, 2.0) if u0 == 2 else (1.0, 1.5, 2.0)
            m0 = sc.as_unit_float(pixmig_cl.upsample(source, u0))
            y0 = y_of(m0)[..., :1]
            for n in steps_list:
                for g in gains:
                    y = cached(f"{name}_v2_u{u0}_n{n}_g{g:g}",
                               lambda: ft.ff_upscale(y0, shape, n_steps=n, gain=g))
                    r = with_y(y, mig)
                    lab = f"V2 mig{u0}x + FF {n} step{'s' if n > 1 else ''} g{g:g}"
                    add(lab, name, r, source, original, keep=True)
                    add(lab + " + BP6", name, ft.back_project(np.clip(r, 0, 1), source),
                        source, original, keep=True)

        # ---- V3: FF 8 of 9 steps, last step pasted onto migrate's Y
        y8 = cached(f"{name}_ff8of9", lambda: ff_first_steps(y_of(srcf)[..., :1], shape, 9, 8))
        pasted = cached(f"{name}_ff_last_pasted",
                        lambda: ft.ff_step(y8, *shape) - ft.resize(y8, *shape))
        mig_y = y_of(mig)[..., :1]
        for g in (1.0, 1.5, 2.0, 3.0):
            r = with_y(mig_y + g * pasted, mig)
            add(f"V3 mig_Y + {g:g}*last-step paste", name, r, source, original, keep=True)
            add(f"V3 mig_Y + {g:g}*last-step paste + BP6", name,
                ft.back_project(np.clip(r, 0, 1), source), source, original, keep=True)
        print(f"{name} done, {time.time() - t_start:.0f} s", flush=True)

    # ---------------------------------------------------------------- table
    names = sc.PHOTOS
    lines = ["| variant | " + " | ".join(f"{n} PSNR / BP / grad" for n in names)
             + " | PSNR>=bic all | grad>=0.8 all |", "|---|" + "---:|" * (len(names) + 2)]
    for label, per in rows.items():
        cells = []
        ok_p = ok_g = True
        for n in names:
            p, b, g = per[n]
            mark = "" if p >= BICUBIC_GOAL[n] else " (<bic)"
            mark += " *" if (p >= BICUBIC_GOAL[n] and g >= 0.8) else ""
            cells.append(f"{p:.2f}{mark} / {b:.2f} / {g:.3f}")
            ok_p &= p >= BICUBIC_GOAL[n]
            ok_g &= g >= 0.8
        lines.append(f"| {label} | " + " | ".join(cells)
                     + f" | {'yes' if ok_p else 'no'} | {'yes' if ok_g else 'no'} |")
    # best ratio at PSNR >= bicubic, per photo, over combination variants (V*)
    lines += ["", "Best grad ratio at PSNR >= bicubic, per photo, over the V* rows:", "",
              "| photo | bicubic PSNR goal | best ratio | setting | its PSNR |", "|---|---:|---:|---|---:|"]
    for n in names:
        cand = [(per[n][2], lab, per[n][0]) for lab, per in rows.items()
                if lab.startswith("V") and per[n][0] >= BICUBIC_GOAL[n]]
        g, lab, p = max(cand)
        lines.append(f"| {n} | {BICUBIC_GOAL[n]:.2f} | {g:.3f} | {lab} | {p:.2f} |")
    both = [lab for lab, per in rows.items()
            if all(per[n][0] >= BICUBIC_GOAL[n] and per[n][2] >= 0.8 for n in names)]
    allp = [(min(per[n][2] for n in names), lab) for lab, per in rows.items()
            if lab.startswith("V") and all(per[n][0] >= BICUBIC_GOAL[n] for n in names)]
    best_min, best_lab = max(allp)
    lines += ["", f"Single settings meeting BOTH goals on all three photos: "
              f"{', '.join(both) if both else 'none'}.",
              f"Best single setting with PSNR >= bicubic on all three (max of the min ratio): "
              f"{best_lab}: ratios " + " / ".join(f"{rows[best_lab][n][2]:.3f}" for n in names)
              + ", PSNR " + " / ".join(f"{rows[best_lab][n][0]:.2f}" for n in names)]
    lines = ["pixmig bicubic PSNR thresholds (exact): " + " / ".join(f"{BICUBIC_GOAL[n]:.4f}" for n in names)
             + "; (<bic) = below it; * = both goals met on that photo. Cells: PSNR dB / back-proj PSNR dB / grad p99 ratio.",
             ""] + lines
    md = "\n".join(lines)
    print(md)
    (OUT / "results.md").write_text(md + "\n")

    # ---------------------------------------------------------------- crop
    from PIL import Image
    original = sc.photo("astronaut", S, None)
    sl = (slice(40, 240), slice(150, 350))
    gap = np.ones((200, 4, 3))
    strip = np.hstack([original[sl], gap, images["migrate"][sl], gap, images[best_lab][sl]])
    Image.fromarray(sc.to_uint8(strip)).save(OUT / "crop.png")
    print("crop: original | migrate |", best_lab, f"; total {time.time() - t_start:.0f} s;",
          f"files in {OUT}")


if __name__ == "__main__":
    main()
