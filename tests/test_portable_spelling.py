"""The kernels as GPUs build them: without PIXMIG_POCL (kernels/builtins.h).

On PoCL the runtime adds -DPIXMIG_POCL, which swaps standard functions for
clang builtins, vector-load casts, mask registers and unroll pragmas.  Every
other device compiles the standard spelling, which CI would otherwise never
build.  Each pipeline here runs both ways on PoCL, from a fresh build, and the
results must agree: bit for bit where the two spellings round alike, else
within the stated tolerance."""

import numpy as np
import pytest

import pixmig_cl



def _portable(rt, monkeypatch):
    monkeypatch.setattr(rt, "base_options",
                        tuple(o for o in rt.base_options if o != "-DPIXMIG_POCL"))


def _photo():
    """A 40 x 48 crop of the astronaut's badge and suit: edges, texture, flat."""
    from skimage.data import astronaut

    return np.ascontiguousarray(astronaut()[150:190, 180:228], np.float32) / 255


CASES = {
    "migrate": lambda im: pixmig_cl.upsample(im, 4),
    "migrate, fidelity": lambda im: pixmig_cl.upsample(im, 4, fidelity=2, backproject=0),
    "migrate, thesis": lambda im: pixmig_cl.upsample(im, 4, preset="thesis"),
    "bicubic": lambda im: pixmig_cl.upsample(im, 3, method="bicubic"),
    "nearest, uint8": lambda im: pixmig_cl.upsample((im * 255).astype(np.uint8), 3,
                                                    method="nearest"),
    "roundup": lambda im: pixmig_cl.upsample(im, 4, method="roundup"),
    "roundup, edge penalty": lambda im: pixmig_cl.upsample(im, 4, method="roundup",
                                                           edge_penalty=0.5),
    "geodesic": lambda im: pixmig_cl.upsample(im, 4, method="geodesic"),
    "enrich": lambda im: pixmig_cl.enrich(im, textures=("noise", "canvas", "gravel"),
                                          strength=0.3, seed=4),
    "warp + watercolor": lambda im: pixmig_cl.warp(im, seed=3, segment_size=12,
                                                   iterations=20),
    "watercolor, full": lambda im: pixmig_cl.watercolor(im, full=True, seed=2),
    "segment": lambda im: pixmig_cl.segment(im, segment_size=10),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_standard_spelling_agrees_with_pocls(rt, monkeypatch, name):
    run = CASES[name]
    image = _photo()
    want = np.asarray(run(image))
    _portable(rt, monkeypatch)
    got = np.asarray(run(image))
    built = {opts for (_, opts, _) in rt._threads.__dict__.get("kernels", {})}
    assert any("PIXMIG_POCL" not in opts for opts in built)   # the other spelling ran
    assert got.shape == want.shape and got.dtype == want.dtype
    np.testing.assert_array_equal(got, want, err_msg=name)
