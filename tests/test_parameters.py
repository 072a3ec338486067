"""Public functions check their keyword arguments up front, naming the bad one."""

import numpy as np
import pytest

import pixmig_cl
from pixmig_cl.checks import ParameterError
from pixmig_cl import geodesic
from pixmig_cl.compare import compare_sheet

IMAGE = np.random.default_rng(3).integers(0, 256, (8, 9, 3), dtype=np.uint8)


@pytest.mark.parametrize("params, needle", [
    (dict(anchor=-1), "anchor must be a finite number >= 0, got -1"),
    (dict(time_step=0), "time_step must be a finite number > 0"),
    (dict(max_offset=-1.0), "max_offset must be a finite number > 0"),
    (dict(pinned=-1), "pinned must be a whole number >= 0"),
    (dict(edge_reach=-3), "edge_reach must be a whole number from 0 to 4"),
    (dict(fidelity=-1), "fidelity must be a whole number >= 0"),
    (dict(iterations=2.5), "iterations must be a whole number >= 0, got 2.5"),
    (dict(iterations="10"), "iterations must be a whole number >= 0, got '10'"),
    (dict(damping=float("nan")), "damping must be a finite number"),
    (dict(rank_top=0.9), "rank_top must not exceed rank_mid"),
    (dict(mass_from_springs="yes"), "mass_from_springs must be true or false"),
    (dict(nope=1), "unknown migrate parameter(s) nope"),
    # Beyond float32's products: a time step of 1e30 drew streaks with no error.
    (dict(time_step=1e30), "time_step must be at most 1e+06 (the device computes in float32)"),
    (dict(home_pull=1e308), "home_pull must be at most 1e+06"),
])
def test_migrate_parameters_are_checked(params, needle):
    with pytest.raises(ParameterError) as info:
        pixmig_cl.upsample(IMAGE, 2, **params)
    assert needle in str(info.value)
    # Callers catching either convention see it.
    assert isinstance(info.value, TypeError) and isinstance(info.value, ValueError)


def test_integral_floats_are_accepted_and_typed():
    lattice = pixmig_cl.migrate_lattice(IMAGE, 2, iterations=3.0, pinned=1.0)
    assert lattice.shape == (8, 9, 2) and np.all(np.isfinite(lattice))


@pytest.mark.parametrize("scale", [None, "x", 0, 33, 2.5, True])
def test_scale_is_checked(scale):
    with pytest.raises(ParameterError, match="scale must be a whole number from 1 to 32"):
        pixmig_cl.upsample(IMAGE, scale)


@pytest.mark.parametrize("kwargs, needle", [
    (dict(seed=-1), "seed must be an integer between 0 and 2**32 - 1, got -1"),
    (dict(seed=1.5), "seed must be an integer"),
    (dict(watercolor_size=0), "watercolor_size must be a whole number from 1 to 63"),
    (dict(segment_size=0), "segment_size must be a finite number from 4 to 4000"),
    (dict(iterations=-1), "iterations must be a whole number >= 0"),
    (dict(style="oil"), "unknown style 'oil'"),
    (dict(labels=np.zeros((8, 9), np.float32)), "labels must be non-negative integers"),
    (dict(labels=np.zeros((3, 3), np.int32)), "labels must have shape (8, 9)"),
    (dict(damping_typo=1), "unknown warp parameter(s) damping_typo"),
    (dict(time_step=1e20), "time_step must be at most 1e+06"),
])
def test_warp_arguments_are_checked_before_any_work(kwargs, needle):
    def progress(done, total):
        pytest.fail("the relaxation ran before the bad argument was caught")

    with pytest.raises(ParameterError) as info:
        pixmig_cl.warp(IMAGE, progress=progress, **kwargs)
    assert needle in str(info.value)


@pytest.mark.parametrize("kwargs", [dict(segment_size=0), dict(segment_size=-5),
                                    dict(compactness=0)])
def test_segment_sizes_are_checked(kwargs):
    with pytest.raises(ParameterError, match=next(iter(kwargs))):
        pixmig_cl.segment(IMAGE, **kwargs)


@pytest.mark.parametrize("kwargs, needle", [
    (dict(method="roundup", mask=0), "mask must be a whole number from 1 to"),
    (dict(method="roundup", region=4), "region must be an odd whole number"),
    (dict(method="geodesic", gamma=-1), "gamma must be a finite number >= 0"),
    (dict(method="lanczos"), "unknown method 'lanczos'"),
    (dict(preset="fast"), "unknown preset 'fast'"),
    (dict(tile="x"), "tile (input pixels) must be a whole number >= 1, got 'x'"),
    (dict(tile=0), "tile (input pixels) must be a whole number >= 1, got 0"),
    (dict(method="bicubic", preset="thesis"), "preset applies to method 'migrate' only"),
])
def test_upsample_keywords_raise_parameter_errors(kwargs, needle):
    with pytest.raises(ParameterError) as info:
        pixmig_cl.upsample(IMAGE, 2, **kwargs)
    assert needle in str(info.value)


@pytest.mark.filterwarnings("ignore:the 9x8 image is one region")  # 8 x 9 px: one region
def test_bool_parameters_take_true_false_1_and_0():
    for value in (True, 1, 0, np.bool_(True)):
        assert pixmig_cl.warp(IMAGE, seed=1, smooth=value, style="none").shape == IMAGE.shape
    for value in ("yes", 2, np.ones(2)):
        with pytest.raises(ParameterError, match="smooth must be true or false"):
            pixmig_cl.warp(IMAGE, seed=1, smooth=value)


@pytest.mark.parametrize("call", [
    lambda: pixmig_cl.upsample(IMAGE, 2, progress=5),
    lambda: pixmig_cl.migrate_lattice(IMAGE, 2, progress="bar"),
    lambda: pixmig_cl.warp(IMAGE, seed=1, progress=5),
])
def test_progress_must_be_callable(call):
    with pytest.raises(ParameterError, match="progress must be a function"):
        call()


@pytest.mark.parametrize("kwargs", [dict(cross="yes"), dict(cross=0.5), dict(prefilter=2)])
def test_filter_switches_are_booleans(kwargs):
    with pytest.raises(ParameterError, match="must be true or false"):
        pixmig_cl.upsample(IMAGE, 2, method="roundup", **kwargs)


@pytest.mark.parametrize("call, needle", [
    (lambda: pixmig_cl.roundup(IMAGE, 2, cross="False"), "cross must be true or false"),
    (lambda: pixmig_cl.roundup(IMAGE, 2, prefilter="no"), "prefilter must be true or false"),
    (lambda: geodesic(IMAGE, 2, cross="no"), "cross must be true or false"),
    (lambda: pixmig_cl.watercolor(IMAGE, full="no"), "full must be true or false"),
    (lambda: pixmig_cl.roundup(IMAGE, 2, alpha=True), "alpha must be a finite number"),
    (lambda: pixmig_cl.roundup(IMAGE, 2, edge_penalty=True), "edge_penalty must be a finite"),
    (lambda: pixmig_cl.roundup(IMAGE, 2, region=5.5), "region must be an odd whole number"),
])
def test_the_method_functions_check_like_upsample(call, needle):
    """roundup(), geodesic() and watercolor() once turned any truthy string into True."""
    with pytest.raises(ParameterError, match=needle):
        call()


def test_whole_floats_and_none_mean_the_same_everywhere():
    assert np.array_equal(pixmig_cl.roundup(IMAGE, 2, mask=9.0, region=5.0, passes=1.0),
                          pixmig_cl.roundup(IMAGE, 2, mask=9, region=5, passes=1))
    assert np.array_equal(pixmig_cl.watercolor(IMAGE, size=5.0), pixmig_cl.watercolor(IMAGE, size=5))
    # None keeps the default, for the filter options as for the migrate ones.
    assert np.array_equal(pixmig_cl.upsample(IMAGE, 2, method="roundup", mask=None),
                          pixmig_cl.upsample(IMAGE, 2, method="roundup"))
    assert np.array_equal(pixmig_cl.upsample(IMAGE, 2, iterations=None), pixmig_cl.upsample(IMAGE, 2))


def test_warp_labels_are_renumbered_when_their_numbers_pass_the_pixel_count():
    """labels.max() + 1 entries per table: 10**9 took 7.45 GiB, 2**63 failed."""
    image = np.random.default_rng(0).integers(0, 256, (24, 24, 3), dtype=np.uint8)
    labels = pixmig_cl.segment(image, segment_size=8)
    assert labels.max() > 2  # several regions, or nothing moves and the test proves nothing
    want = pixmig_cl.warp(image, seed=1, labels=labels)
    spread = labels.astype(np.uint64) * np.uint64(10**9)  # the same regions, same order
    assert np.array_equal(pixmig_cl.warp(image, seed=1, labels=spread), want)
    with pytest.warns(UserWarning, match="the labels name one region; a segment size well "
                                         "below 24 gives more"):
        one = pixmig_cl.warp(image, seed=1, labels=np.full((24, 24), 2**63, np.uint64))
        assert np.array_equal(one, pixmig_cl.warp(image, seed=1,
                                                  labels=np.zeros((24, 24), int)))
    assert not np.array_equal(one, want)  # the regions do move the picture


@pytest.mark.parametrize("call, needle", [
    (lambda: pixmig_cl.roundup(IMAGE, 2, mask=2**70), "mask must be a whole number from 1 to 256, "
                                                       "got about 1e21"),
    (lambda: pixmig_cl.roundup(IMAGE, 2, mask=1e300), "got 1e+300"),
    (lambda: pixmig_cl.watercolor(IMAGE, size=10**400), "size must be a whole number"),
    (lambda: pixmig_cl.roundup(IMAGE, 2, alpha=10**400), "alpha must be a finite number"),
])
def test_huge_numbers_are_parameter_errors_with_short_messages(call, needle):
    """np.isfinite cannot take 2**64 and beyond: a TypeError escaped as an internal error."""
    with pytest.raises(ParameterError) as info:
        call()
    assert needle in str(info.value) and len(str(info.value)) < 120


def test_watercolor_checks_full_before_any_upload(monkeypatch):
    from pixmig_cl import stages

    monkeypatch.setattr(stages, "to_device", lambda *a: pytest.fail("uploaded first"))
    with pytest.raises(ParameterError, match="full must be true or false"):
        pixmig_cl.watercolor(IMAGE, full="no")


def test_messages_show_numbers_plainly_and_counts_are_bounded():
    from pixmig_cl.checks import check_int

    for value, shown in ((np.int64(300), "got 300"), (np.float32(300.0), "got 300"),
                         (123456789.0, "got 123456789"), (-2**70, "got about -1e21")):
        with pytest.raises(ParameterError, match=shown + "$"):
            check_int("mask", value, low=1, high=256)
    # No upper bound of their own: 10**400 passes would run forever.
    with pytest.raises(ParameterError, match="passes must be below 2\\*\\*31"):
        pixmig_cl.roundup(IMAGE, 2, passes=10**400)
    with pytest.raises(ParameterError, match="iterations must be below 2\\*\\*31"):
        pixmig_cl.warp(IMAGE, seed=1, iterations=2**40)


def test_warp_substeps_are_bounded_and_progress_counts_iterations():
    from pixmig_cl import warping

    assert warping._substeps(1e12, 2000.0, 0.3) == warping.MAX_SUBSTEPS
    image = np.random.default_rng(0).integers(0, 256, (30, 30, 3), dtype=np.uint8)
    seen = []
    pixmig_cl.warp(image, seed=1, strength=100, iterations=10, segment_size=8,
                   progress=lambda done, total: seen.append((done, total)))
    assert seen and seen[-1] == (10, 10)


@pytest.mark.parametrize("shape, kwargs, advice", [
    ((40, 50, 3), dict(segment_size=400), "use a segment size well below 40"),
    ((3, 3, 3), dict(segment_size=4), "too small for two regions"),
    ((1, 24, 3), dict(segment_size=4), "one pixel high or wide, so nothing moves"),
])
def test_one_region_advice_fits_the_case(shape, kwargs, advice):
    image = np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)
    with pytest.warns(UserWarning, match=advice):
        pixmig_cl.warp(image, seed=1, style="none", **kwargs)


def test_every_operation_is_a_function_of_the_package():
    """`pixmig_cl.geodesic(image, 2)`, not a module of that name (skimage's convention)."""
    import inspect

    import pixmig_cl

    for name in ("upsample", "migrate_lattice", "warp", "segment", "watercolor", "roundup",
                 "geodesic", "enrich"):
        operation = getattr(pixmig_cl, name)
        assert inspect.isfunction(operation), (name, operation)
        first, *options = inspect.signature(operation).parameters.values()
        assert first.name == "image", name
        # image first, then at most the scale by position; every option by keyword only
        assert all(p.kind in (p.KEYWORD_ONLY, p.VAR_KEYWORD) for p in options
                   if p.name != "scale"), name
    assert set(pixmig_cl.__all__) <= set(dir(pixmig_cl))


# ---- the second 2026-12-13 API walkthrough ----

def test_a_device_that_matches_nothing_is_a_parameter_error():
    import pixmig_cl
    from pixmig_cl.checks import ParameterError
    from pixmig_cl.runtime import OpenCLUnavailable

    image = np.zeros((4, 4, 3), np.uint8)
    for call in (lambda: pixmig_cl.upsample(image, 2, device="no-such-device"),
                 lambda: pixmig_cl.warp(image, seed=1, device="no-such-device"),
                 lambda: pixmig_cl.watercolor(image, device="no-such-device")):
        with pytest.raises(ParameterError, match="no OpenCL device matches 'no-such-device'") \
                as caught:
            call()
        assert isinstance(caught.value, OpenCLUnavailable)  # still, for callers catching that


@pytest.mark.parametrize("row_offset", [None, float("nan"), float("inf"), 2**31, -1, 1.5])
def test_enrich_row_offset_is_checked_even_at_strength_0(row_offset):
    import pixmig_cl
    from pixmig_cl.checks import ParameterError

    image = np.zeros((4, 4, 3), np.uint8)
    for strength in (0, 0.5):
        with pytest.raises(ParameterError, match="row_offset must be a whole number from 0 to"):
            pixmig_cl.enrich(image, strength=strength, row_offset=row_offset)


def test_max_offset_is_bounded_and_an_unhashable_preset_is_named():
    import pixmig_cl
    from pixmig_cl.checks import ParameterError

    image = np.zeros((6, 6, 3), np.uint8)
    for value in (3e9, 1e300, 17):
        with pytest.raises(ParameterError, match="max_offset must be"):
            pixmig_cl.upsample(image, 2, max_offset=value)
    assert pixmig_cl.upsample(image, 2, max_offset=16).shape == (12, 12, 3)
    for preset in (["thesis"], {}):
        with pytest.raises(ParameterError, match="unknown preset .*; choose one of default"):
            pixmig_cl.upsample(image, 2, preset=preset)


def test_negative_labels_name_their_minimum():
    import pixmig_cl
    from pixmig_cl.checks import ParameterError

    with pytest.raises(ParameterError, match="got a minimum of -1"):
        pixmig_cl.warp(np.zeros((8, 8, 3), np.uint8), seed=1, labels=np.full((8, 8), -1))


def test_whole_number_floats_are_taken_for_8_or_16_bit_data():
    import warnings

    import pixmig_cl

    ramp = np.tile(np.arange(0, 256, 16, dtype=np.float32), (8, 1))
    with pytest.warns(UserWarning, match="whole numbers up to 240: floats are taken as 0-1, so "
                                         "it looks like 8-bit data; scale it by 1/255") as got:
        pixmig_cl.upsample(ramp, 2, method="nearest")
    assert got[0].filename == __file__  # the caller's line, however deep the check ran
    with pytest.warns(UserWarning, match="16-bit data; scale it by 1/65535"):
        pixmig_cl.watercolor(ramp * 200)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        pixmig_cl.warp(ramp, seed=1, segment_size=4, style="none")  # segment reads it too
    assert [str(w.message).count("whole numbers") for w in caught] == [1], caught
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pixmig_cl.upsample(ramp / 255, 2, method="nearest")  # 0-1: nothing to say
        pixmig_cl.upsample(ramp / 100, 2, method="nearest")  # HDR above 1, not whole
        pixmig_cl.upsample(np.ones((4, 4), np.float32), 2, method="nearest")  # 0 and 1 only
        classes = np.arange(12, dtype=np.float32).reshape(3, 4) % 5  # a class map, 0-4
        pixmig_cl.upsample(classes, 2, method="nearest")
        hdr = np.full((8, 8), 0.4, np.float32)
        hdr[2:4, 2:4] = 900.0  # the sun in a linear HDR picture: most of it below 1
        pixmig_cl.upsample(hdr, 2, method="nearest")


def test_a_migrate_params_given_as_preset_says_how_to_pass_it():
    import dataclasses

    import pixmig_cl

    params = dataclasses.replace(pixmig_cl.MigrateParams(), iterations=5)
    with pytest.raises(ParameterError, match=r"pass its fields: upsample\(image, scale, "
                                             r"\*\*dataclasses.asdict\(params\)\)"):
        pixmig_cl.upsample(IMAGE, 2, preset=params)
    assert pixmig_cl.upsample(IMAGE, 2, **dataclasses.asdict(params)).shape[:2] == (
        2 * IMAGE.shape[0], 2 * IMAGE.shape[1])


def test_floats_on_a_0_255_scale_are_named_whole_numbers_or_not(rng):
    """skimage's resize(..., preserve_range=True) gives 0-255 floats that are not whole
    numbers: they went through silently (67/255 off migrate's result of x / 255), and
    estimate_noise read 0.395 instead of 0.0016."""
    import pixmig_cl
    from skimage.transform import resize

    photo = resize(rng.integers(0, 256, (16, 16)).astype(np.uint8), (20, 20),
                   preserve_range=True)
    assert photo.max() > 16 and not np.array_equal(photo, np.floor(photo))
    for call in (lambda: pixmig_cl.upsample(photo, 2, method="nearest"),
                 lambda: pixmig_cl.estimate_noise(photo)):
        with pytest.warns(UserWarning, match=r"half of them above 4: floats are taken as 0-1 "
                                             r".*0-255 scale; scale it by 1/255 first"):
            call()
    # A cubic zoom overshoots below 0 and past 255: still 0-255 data, not 0-65535.
    from scipy import ndimage

    zoomed = ndimage.zoom(rng.integers(0, 256, (16, 16)).astype(float), 1.5, order=3)
    assert zoomed.min() < 0 and zoomed.max() > 255
    with pytest.warns(UserWarning, match=r"0-255 scale; scale it by 1/255 first"):
        pixmig_cl.upsample(zoomed, 2, method="nearest")


def test_an_hdr_picture_is_not_taken_for_0_255_data_by_its_parts(rng):
    """A band or a crop of a bright sky looked like 0-255 data: the per-band enrich
    and the compare sheet's crops warned where the whole picture did not."""
    import warnings

    import pixmig_cl
    from pixmig_cl import compare
    from pixmig_cl.upsample import ScaledFloatWarning

    hdr = np.full((48, 48), 0.34, np.float32)
    hdr[12:40, 12:40] = 20.0  # a bright region, a third of the picture
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScaledFloatWarning)
        pixmig_cl.upsample(hdr, 2, method="nearest")
        compare.compare_sheet(hdr, 2, crop=(16, 16, 20, 20), methods=["nearest", "bicubic"])


def test_bad_texture_lists_are_parameter_errors():
    import pixmig_cl

    image = np.zeros((4, 4, 3), np.uint8)
    for textures, needle in ((("noise",), "needs at least 2 textures"), (5, "list of names"),
                             (("noise", 3), "a name or a path"), (("noise", "nope"), "unknown")):
        with pytest.raises(ParameterError, match=needle):
            pixmig_cl.enrich(image, textures=textures)


@pytest.mark.parametrize("call, needle", [
    (lambda: pixmig_cl.upsample(IMAGE, 2, device=2.5), "device must be an index"),
    (lambda: pixmig_cl.upsample(IMAGE, 2, tile=-1), "tile (input pixels)"),
    (lambda: pixmig_cl.migrate_lattice(IMAGE, 2, device=[0]), "device must be"),
    (lambda: pixmig_cl.segment(IMAGE, backend="scikit-image", device=2.5), "device must be"),
    (lambda: pixmig_cl.warp(IMAGE, device=""), "got an empty string"),
    (lambda: pixmig_cl.warp(IMAGE, style="none", watercolor_size="abc"), "watercolor_size"),
    (lambda: pixmig_cl.warp(IMAGE, style="none", watercolor_size=-5), "watercolor_size"),
    (lambda: pixmig_cl.enrich(IMAGE, strength=0, value_range="bad"), "value_range"),
    (lambda: pixmig_cl.enrich(IMAGE, strength=0, device=2.5), "device must be"),
    (lambda: pixmig_cl.watercolor(IMAGE, device=2.5), "device must be"),
])
def test_keywords_are_checked_before_the_image_is_touched(monkeypatch, call, needle):
    """API review: a bad device or tile was found only after converting the image
    (15 s on 8000^2 RGBA); some keywords were never checked where unused."""
    import importlib

    def untouched(*args, **kwargs):
        raise AssertionError("the image was converted before the keywords were checked")

    for name in ("upsample", "tiling", "warping", "enrichment", "painterly"):
        module = importlib.import_module(f"pixmig_cl.{name}")
        if hasattr(module, "_as_float_image"):
            monkeypatch.setattr(module, "_as_float_image", untouched)
    with pytest.raises(ParameterError) as info:
        call()
    assert needle in str(info.value)


@pytest.mark.parametrize("call, message", [
    (lambda: pixmig_cl.upsample(IMAGE, 2, rank_top=1.0000001),
     "rank_top must be a finite number from 0 to 1, got 1.0000001"),
    (lambda: pixmig_cl.enrich(IMAGE, row_offset=2**31),
     "row_offset must be a whole number from 0 to 2147483647, got 2147483648"),
])
def test_a_value_just_out_of_range_is_shown_as_given(call, message):
    """API review: 1.0000001 was shown as "got 1" beside "from 0 to 1"."""
    with pytest.raises(ParameterError) as info:
        call()
    assert str(info.value) == message


@pytest.mark.parametrize("call, needle", [
    (lambda: pixmig_cl.upsample(IMAGE, 2, home_pul=0), "home_pul (did you mean home_pull?)"),
    (lambda: pixmig_cl.upsample(IMAGE, 2, devce="0"), "devce (did you mean device?)"),
    (lambda: pixmig_cl.upsample(IMAGE, 2, method="roundup", pases=1),
     "unknown roundup parameter(s) pases (did you mean passes?); known: alpha, cross"),
    (lambda: pixmig_cl.migrate_lattice(IMAGE, 2, nope=1), "unknown migrate parameter(s) nope;"),
    (lambda: pixmig_cl.warp(IMAGE, sead=1), "sead (did you mean seed?)"),
    (lambda: pixmig_cl.roundup(IMAGE, 2, pases=1),
     "unknown roundup option(s) pases (did you mean passes?); known: alpha, cross, device"),
    (lambda: pixmig_cl.geodesic(IMAGE, 2, gama=1), "gama (did you mean gamma?)"),
    (lambda: pixmig_cl.enrich(IMAGE, texture="noise"), "texture (did you mean textures?)"),
    (lambda: pixmig_cl.watercolor(IMAGE, sise=3), "sise (did you mean size?)"),
    (lambda: pixmig_cl.segment(IMAGE, segment_sise=20), "(did you mean segment_size?)"),
    (lambda: pixmig_cl.choose_device(sepc="0"), "sepc (did you mean spec?); known: spec"),
    (lambda: pixmig_cl.list_devices(foo=1), "list_devices takes no options; got foo"),
    (lambda: pixmig_cl.roundup(IMAGE, scael=2), "scael (did you mean scale?)"),
    (lambda: pixmig_cl.upsample(IMAGE, 2, method="bicubic", devic="0"),
     "method 'bicubic' takes no parameters; got devic (did you mean device?)"),
    # migrate_lattice has no tile or method: nothing to suggest, least of all themselves.
    (lambda: pixmig_cl.migrate_lattice(IMAGE, 2, tile=4), "unknown migrate parameter(s) tile;"),
    (lambda: pixmig_cl.migrate_lattice(IMAGE, 2, method="migrate"),
     "unknown migrate parameter(s) method;"),
])
def test_unknown_keywords_name_the_closest_option(call, needle):
    # Python's own "got an unexpected keyword argument" named neither the
    # options nor the one meant; a far name gets the list without a guess.
    with pytest.raises(ParameterError) as info:
        call()
    assert needle in str(info.value)
    assert "\n" not in str(info.value)


def test_keyword_checked_functions_keep_their_signature_and_docs():
    import inspect

    for function in (pixmig_cl.roundup, pixmig_cl.geodesic, pixmig_cl.enrich,
                     pixmig_cl.watercolor, pixmig_cl.segment, pixmig_cl.choose_device):
        assert "*args" not in str(inspect.signature(function)), function.__name__
        assert function.__doc__ and "Parameters" in function.__doc__, function.__name__
    with pytest.raises(ParameterError, match="unknown geodesic option"
                                             r"\(s\) zzz; known: cross, device, gamma, mask, tile$"):
        pixmig_cl.geodesic(IMAGE, 2, zzz=1)


@pytest.mark.parametrize("call, needle", [
    (lambda: pixmig_cl.upsample(IMAGE, 2, lattice_rows="x"), "lattice_rows must be a whole"),
    (lambda: pixmig_cl.upsample(IMAGE, 2, lattice_rows=[8]), "lattice_rows must be a whole"),
    (lambda: pixmig_cl.upsample(IMAGE, 2, band_budget=None), "band_budget (bytes) must be"),
    (lambda: pixmig_cl.upsample(IMAGE, 2, method="bicubic", lattice_rows=8),
     "lattice_rows applies to method 'migrate' only"),
    (lambda: pixmig_cl.upsample(IMAGE, 2, method=np.array(["bicubic", "x"])), "unknown method"),
    (lambda: pixmig_cl.warp(IMAGE, style=np.array(["none", "x"])), "unknown style"),
    (lambda: pixmig_cl.segment(IMAGE, backend=np.array(["opencl", "x"])), "backend must be"),
    (lambda: pixmig_cl.segment(IMAGE, distance=np.array(["sum", "x"])), "distance must be"),
    (lambda: pixmig_cl.enrich(IMAGE, value_range="01"), "value_range must be a pair"),
])
def test_odd_values_of_the_less_used_keywords_are_named(call, needle):
    # Each gave a bare int() error, numpy's "truth value of an array is
    # ambiguous", or (value_range "01") was taken as (0, 1).
    with pytest.raises(ParameterError) as info:
        call()
    assert needle in str(info.value)


@pytest.mark.parametrize("call", [
    lambda: pixmig_cl.enrich(IMAGE, strength=0, device="no such device"),
    lambda: pixmig_cl.segment(IMAGE, backend="scikit-image", device="no such device")])
def test_a_device_that_does_not_exist_is_an_error_where_it_goes_unused(call):
    from pixmig_cl.runtime import DeviceNotFound

    with pytest.raises(DeviceNotFound, match="no OpenCL device matches 'no such device'"):
        call()


@pytest.mark.parametrize("call, needle", [
    # Options that would do nothing are refused in Python as the CLI refuses them.
    (lambda: pixmig_cl.watercolor(IMAGE, seed=3), "seed applies to full=True only"),
    (lambda: pixmig_cl.watercolor(IMAGE, paper=0.5, edges=0), "paper, edges apply to full=True"),
    (lambda: geodesic(IMAGE, 2, mask=1, gamma=2.0), "mask=1 is the seed pixel alone"),
    (lambda: pixmig_cl.upsample(IMAGE, 2, method="geodesic", mask=1, gamma=0.5),
     "mask=1 is the seed pixel alone"),
    (lambda: pixmig_cl.warp(IMAGE, style="none", watercolor_size=3),
     "watercolor_size applies to style 'watercolor'"),
    # Names that belong elsewhere say where.
    (lambda: pixmig_cl.upsample(IMAGE, 2, mask=9),
     "mask is an option of upsample(method='roundup' or 'geodesic'); known:"),
    (lambda: pixmig_cl.upsample(IMAGE, 2, gamma=2),
     "gamma is an option of upsample(method='geodesic'); known:"),
    (lambda: pixmig_cl.upsample(IMAGE, 2, method="roundup", gamma=2),
     "gamma is an option of upsample(method='geodesic'); known:"),
    (lambda: pixmig_cl.upsample(IMAGE, 2, method="geodesic", iterations=5),
     "iterations is a parameter of upsample(method='migrate'); known:"),
    (lambda: pixmig_cl.roundup(IMAGE, 2, gamma=2),
     "unknown roundup option(s) gamma; gamma is an option of upsample(method='geodesic')"),
    (lambda: geodesic(IMAGE, 2, iterations=5),
     "unknown geodesic option(s) iterations; iterations is a parameter of upsample("),
    (lambda: pixmig_cl.migrate_lattice(IMAGE, 2, method="bicubic"),
     "this function is pixel migration only: leave method out"),
    (lambda: pixmig_cl.warp(IMAGE, backend="scikit-image"),
     "backend belongs to the segmentation: pass labels=segment(image, backend=...)"),
    (lambda: pixmig_cl.estimate_noise(IMAGE, channel_axis=-1),
     "unknown estimate_noise option(s) channel_axis"),
    (lambda: compare_sheet(IMAGE, 2, methods=[]), "no methods given"),
    (lambda: compare_sheet(IMAGE, 2, methods=["foo"]), "unknown method(s) foo"),
    (lambda: compare_sheet(IMAGE, 2, crop=(0, 0, 99, 2)), "reaches outside"),
])
def test_do_nothing_options_and_misplaced_names_are_parameter_errors(call, needle):
    with pytest.raises(ParameterError) as caught:
        call()
    assert needle in str(caught.value)


def test_the_defaults_of_the_refused_combinations_still_pass():
    # Given at their defaults, the options above do nothing and are harmless,
    # also as the device's float32 (0.35 and 0.6 are not exact there).
    assert pixmig_cl.watercolor(IMAGE, seed=0, paper=0.25).shape == IMAGE.shape
    assert pixmig_cl.watercolor(IMAGE, turbulence=np.float32(0.35),
                                edges=np.float32(0.6)).shape == IMAGE.shape
    assert geodesic(IMAGE, 2, mask=1, gamma=1.0).shape == (16, 18, 3)
    image = np.random.default_rng(0).integers(0, 256, (24, 24), dtype=np.uint8)
    assert pixmig_cl.warp(image, style="none", watercolor_size=5, seed=1,
                          segment_size=8).shape == (24, 24)


def test_an_integer_dtype_we_cannot_read_says_how_to_convert_it():
    with pytest.raises(ValueError, match=r"unsupported image dtype int32; use uint8, uint16, "
                                         r"bool or float: convert it first, e\.g\. "
                                         r"image\.astype\(numpy\.uint16\)"):
        pixmig_cl.upsample(IMAGE.astype(np.int32), 2)


def test_every_migrate_field_is_in_the_attributes_section():
    # --help points to pixmig_cl.MigrateParams for the names: each must be there.
    import dataclasses
    import re

    attributes = pixmig_cl.MigrateParams.__doc__.split("Attributes\n    ----------")[1]
    entries = [line for line in attributes.splitlines() if re.match(r"    [a-z]", line)]
    named = {name for line in entries for name in re.findall(r"[a-z_]+", line.split(":")[0])}
    fields = {f.name for f in dataclasses.fields(pixmig_cl.MigrateParams)}
    assert fields <= named, sorted(fields - named)


def test_the_flattening_advice_does_not_lead_into_the_gamma_refusal():
    strip = (np.arange(12).reshape(1, 12) * 20).astype(np.uint8)
    with pytest.warns(UserWarning, match=r"a mask of 1 keeps its detail \(without "
                                         r"gamma: a mask of 1 grows nothing for it to weigh\)"):
        pixmig_cl.upsample(strip, 2, method="geodesic", gamma=2)
    assert pixmig_cl.upsample(strip, 2, method="geodesic", mask=1).shape == (2, 24)


def test_the_0_255_reading_samples_every_channel_and_spares_label_maps(rng):
    """A step of whole samples that was a multiple of 3 read only red (1080 x 1920
    RGB); a 0-9 label map of whole numbers was taken for 0-255 data."""
    import warnings

    import pixmig_cl
    from pixmig_cl.upsample import ScaledFloatWarning, _warn_if_integer_scaled

    picture = np.dstack([rng.random((1080, 1920)) * 3, 60 + rng.random((1080, 1920)) * 120,
                         150 + rng.random((1080, 1920)) * 100])
    with pytest.warns(ScaledFloatWarning, match="0-255 scale"):
        _warn_if_integer_scaled(picture, "image")
    labels = (np.arange(64, dtype=np.float32).reshape(8, 8) % 10)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScaledFloatWarning)
        pixmig_cl.upsample(labels, 2, method="nearest")
