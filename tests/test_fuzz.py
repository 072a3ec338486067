"""Fuzzing the CLI with corrupted PNG, JPEG and TIFF files (issue 5, "Hardening").

Small valid seed images are made here, then damaged with a fixed seed: bits
flipped, bytes overwritten, inserted or deleted, spans repeated, the file cut
short, header fields (sizes) overwritten; half of the damaged PNGs get their
chunk CRCs recomputed so the damage reaches the decoders instead of stopping at
the CRC check.  Every case runs ``pixmig upsample`` in-process and must exit 0
(a complete, readable output of the right shape) or 2 (one ``pixmig: error:``
line, no output), never anything else, and must leave no temporary file in
the output folder.  A watchdog turns a hang into a failure.  One batch of
damaged files also runs in a real subprocess with a timeout.
"""

import faulthandler
import os
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np

from pixmig_cl import cli
from pixmig_cl.imagefile import read_image, write_image

SEED = 20260505
CASES_PER_FORMAT = 200  # 600 in-process cases in all
HANG_SECONDS = 120      # the watchdog: a single case this long is a hang


def _seeds(folder: Path, rng) -> dict:
    """Small valid files of every kind pixmig reads, {format: [path, ...]}."""
    yy, xx = np.mgrid[:12, :14]
    rgb = np.stack([yy * 20, xx * 18, (yy + xx) * 9], -1).astype(np.uint8)
    rgb[3:9, 4:10] = (250, 30, 30)  # an edge for migrate to find
    grey = rgb[..., 1]
    alpha = np.dstack([rgb, np.where(xx > 6, 255, 90).astype(np.uint8)])
    seeds = {"png": [], "jpg": [], "tif": []}

    def add(kind, name, image, **save):
        path = folder / f"{name}.{kind}"
        if save:
            from PIL import Image

            Image.fromarray(image).save(path, **save)
        else:
            write_image(path, image)
        seeds[kind].append(path)

    add("png", "rgb8", rgb)
    add("png", "rgba8", alpha)
    add("png", "grey8", grey)
    add("png", "rgb16", rgb.astype(np.uint16) * 257)  # libpng (imagecodecs), pypng where it cannot
    from PIL import Image

    pal = folder / "palette.png"
    Image.fromarray(rgb).quantize(16).save(pal)
    seeds["png"].append(pal)
    add("jpg", "rgb", rgb)
    add("jpg", "grey", grey)
    add("jpg", "progressive", rgb, format="JPEG", progressive=True, quality=80)
    add("tif", "rgb8", rgb)
    add("tif", "grey16", grey.astype(np.uint16) * 200)
    add("tif", "float", rng.random((10, 9, 3), dtype=np.float32))
    add("tif", "rgba", alpha)
    import tifffile

    packed = folder / "deflate.tif"
    tifffile.imwrite(packed, rgb, compression="zlib")
    seeds["tif"].append(packed)
    return seeds


def _fix_png_crcs(data: bytes) -> bytes:
    """Recompute every chunk's CRC, so the damage gets past the CRC check."""
    out, at = bytearray(data[:8]), 8
    while at + 12 <= len(data):
        length = int.from_bytes(data[at:at + 4], "big")
        end = at + 12 + length
        if end > len(data):
            break
        body = data[at + 4:at + 8 + length]
        out += data[at:at + 4] + body + zlib.crc32(body).to_bytes(4, "big")
        at = end
    return bytes(out + data[at:])


def _damage(data: bytes, rng, kind: str) -> tuple[bytes, str]:
    data = bytearray(data)
    how = rng.choice(["flip", "overwrite", "insert", "delete", "repeat", "truncate", "header"])
    n = len(data)
    if how == "flip":
        for _ in range(int(rng.integers(1, 9))):
            data[int(rng.integers(n))] ^= 1 << int(rng.integers(8))
    elif how == "overwrite":
        at = int(rng.integers(n))
        data[at:at + int(rng.integers(1, 16))] = rng.bytes(int(rng.integers(1, 16)))
    elif how == "insert":
        at = int(rng.integers(n))
        data[at:at] = rng.bytes(int(rng.integers(1, 64)))
    elif how == "delete":
        at = int(rng.integers(n))
        del data[at:at + int(rng.integers(1, 64))]
    elif how == "repeat":
        at = int(rng.integers(n))
        data[at:at] = data[at:at + int(rng.integers(1, 128))]
    elif how == "truncate":
        del data[int(rng.integers(0, n)):]
    else:  # the header: sizes, depths, colour types, offsets
        for _ in range(int(rng.integers(1, 4))):
            at = int(rng.integers(min(n, 40 if kind != "jpg" else 200)))
            data[at] = int(rng.choice([0, 1, 0x7F, 0x80, 0xFF, int(rng.integers(256))]))
    if kind == "png" and rng.random() < 0.5:
        data, how = bytearray(_fix_png_crcs(bytes(data))), how + "+crc"
    return bytes(data), how


def _check_case(code, err, out: Path, out_dir: Path, shape_in):
    assert code in (0, 2), err
    lines = [line for line in err.splitlines() if line.strip()]
    assert all(line.startswith("pixmig: ") for line in lines), err  # no tracebacks, warnings
    errors = [line for line in lines if line.startswith("pixmig: error: ")]
    assert not [p.name for p in out_dir.iterdir() if p.name.startswith(".")]  # no temp file
    if code == 2:
        assert len(errors) == 1, err
        assert not out.exists()
    else:
        assert not errors, err
        result = read_image(out)  # whole and readable
        assert result.shape[:2] == (shape_in[0] * 2, shape_in[1] * 2)
        out.unlink()


def test_fuzz_corrupted_files_through_the_cli(tmp_path, capsys, record_property):
    rng = np.random.default_rng(SEED)
    seeds = _seeds(tmp_path, rng)
    cases, out_dir = tmp_path / "cases", tmp_path / "out"
    cases.mkdir()
    out_dir.mkdir()
    counts = {kind: {0: 0, 2: 0} for kind in seeds}
    slowest, started = 0.0, time.perf_counter()
    faulthandler.dump_traceback_later(HANG_SECONDS, exit=True, file=sys.__stderr__)
    try:
        for kind, paths in seeds.items():
            for index in range(CASES_PER_FORMAT):
                seed_path = paths[index % len(paths)]
                data, how = _damage(seed_path.read_bytes(), rng, kind)
                case = cases / f"{kind}-{index:03d}-{how}.{kind}"
                case.write_bytes(data)
                method = "migrate" if index % 20 == 7 else ("nearest", "bicubic")[index % 2]
                out_ext = kind if index % 3 else "png"
                out = out_dir / f"{case.stem}.{out_ext}"
                tick = time.perf_counter()
                try:
                    code = cli.main(["upsample", str(case), str(out), "-s", "2", "-m", method,
                                     "-q", "--max-pixels", "65536"])
                except SystemExit as exit_:  # argparse only; must not happen here
                    code = exit_.code
                slowest = max(slowest, time.perf_counter() - tick)
                err = capsys.readouterr().err
                shape = None
                if code == 0:
                    shape = read_image(case).shape
                    capsys.readouterr()
                _check_case(code, err, out, out_dir, shape)
                counts[kind][code] += 1
    finally:
        faulthandler.cancel_dump_traceback_later()
    total = sum(sum(c.values()) for c in counts.values())
    elapsed = time.perf_counter() - started
    summary = (f"fuzz: {total} corrupted files through `pixmig upsample` in {elapsed:.1f} s "
               f"(slowest {slowest:.2f} s): " + ", ".join(
                   f"{kind} {c[0]} exit 0 / {c[2]} exit 2" for kind, c in counts.items()))
    record_property("fuzz_cases", total)
    with capsys.disabled():
        print("\n" + summary)
    assert total == CASES_PER_FORMAT * len(seeds) == 600
    for kind, c in counts.items():  # both outcomes happen, so the fuzzing bites
        assert c[0] + c[2] == CASES_PER_FORMAT
        assert c[2] >= CASES_PER_FORMAT // 5, summary
        assert c[0] >= 5, summary


def test_fuzz_batch_in_a_real_process_does_not_hang(tmp_path, capsys):
    rng = np.random.default_rng(SEED + 1)
    seeds = _seeds(tmp_path / ".", rng)
    src = tmp_path / "src"
    src.mkdir()
    names = []
    for kind, paths in seeds.items():
        for index in range(12):
            data, how = _damage(paths[index % len(paths)].read_bytes(), rng, kind)
            (src / f"{kind}-{index:02d}.{kind}").write_bytes(data)
            names.append(f"{kind}-{index:02d}.{kind}")
    out = tmp_path / "out"
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run(
        [sys.executable, "-m", "pixmig_cl.cli", "upsample", str(src), "-o", str(out), "-s", "2",
         "-m", "nearest", "-q", "--max-pixels", "65536"],
        capture_output=True, text=True, timeout=120, cwd=root,
        env={**os.environ, "PYTHONPATH": str(root)})
    assert proc.returncode in (0, 2), proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    summary = lines[-1]
    written, failed = int(summary.split()[0]), int(summary.split(", ")[2].split()[0])
    errors = [line for line in lines[:-1] if line.startswith("pixmig: error: ")]
    assert all(line.startswith("pixmig: ") for line in lines[:-1]), proc.stderr
    assert written + failed == len(names) == 36 and len(errors) == failed
    assert (proc.returncode == 2) == (failed > 0)
    produced = sorted(p.name for p in out.iterdir())
    assert len(produced) == written and not [n for n in produced if n.startswith(".")]
    for name in produced:
        read_image(out / name)
    with capsys.disabled():
        print(f"\nfuzz batch (subprocess): {len(names)} corrupted files, {written} written, "
              f"{failed} refused")
