"""GPU -> CPU fallback (runtime.with_cpu_fallback) and the progress reports."""

import io

import pytest

from pixmig_cl import runtime
from pixmig_cl.progress import Progress


class Terminal(io.StringIO):
    """A stream that says it is a terminal: Progress draws tqdm bars on it."""

    def isatty(self):
        return True


def _entries():
    gpu = runtime.DeviceEntry(0, "Vendor", "Big GPU", "GPU", 100, 8 << 30, 2 << 30)
    cpu = runtime.DeviceEntry(1, "PoCL", "cpu-x86", "CPU", 2, 4 << 30, 1 << 30)
    return [gpu, cpu]


@pytest.fixture
def fake_devices(monkeypatch):
    monkeypatch.setattr(runtime, "list_devices", _entries)
    monkeypatch.delenv("PIXMIG_DEVICE", raising=False)
    monkeypatch.delenv("PYOPENCL_CTX", raising=False)
    monkeypatch.delenv("PIXMIG_NO_CPU_FALLBACK", raising=False)  # as device_check.sh sets


def test_gpu_build_failure_falls_back_to_the_cpu(fake_devices):
    calls, warnings = [], []

    def work(device):
        calls.append(device)
        if device is None:  # the default: the GPU
            raise runtime.KernelBuildError("building kernels/x.cl failed on Big GPU:\nlog")
        return "done on " + device

    assert runtime.with_cpu_fallback(work, None, warn=warnings.append) == "done on 1"
    assert calls == [None, "1"]
    assert len(warnings) == 1 and "\n" not in warnings[0]
    assert "Big GPU failed" in warnings[0] and "PoCL / cpu-x86" in warnings[0]


def test_no_fallback_when_a_gpu_check_asks_for_none(fake_devices, monkeypatch):
    """tools/device_check.sh: a GPU's failure must fail, not pass on the CPU."""
    monkeypatch.setenv("PIXMIG_NO_CPU_FALLBACK", "1")
    calls = []

    def work(device):
        calls.append(device)
        raise runtime.KernelBuildError("building kernels/x.cl failed on Big GPU:\nlog")

    with pytest.raises(runtime.KernelBuildError):
        runtime.with_cpu_fallback(work, None, warn=lambda _: pytest.fail("no fallback"))
    assert calls == [None]
    monkeypatch.setenv("PIXMIG_NO_CPU_FALLBACK", "0")  # 0 is off, as for any switch
    calls.clear()
    with pytest.raises(runtime.KernelBuildError):
        runtime.with_cpu_fallback(work, None, warn=lambda _: None)
    assert calls == [None, "1"]


def test_allocation_failure_falls_back(fake_devices):
    cl = runtime._cl()

    def work(device):
        if device != "1":
            raise cl.MemoryError("clEnqueueNDRangeKernel", cl.status_code.MEM_OBJECT_ALLOCATION_FAILURE,
                                 "MEM_OBJECT_ALLOCATION_FAILURE")
        return 7

    assert runtime.with_cpu_fallback(work, "gpu", warn=lambda _: None) == 7


def test_a_work_group_too_large_for_the_gpu_falls_back(fake_devices, rt):
    """A real INVALID_WORK_GROUP_SIZE, as a GPU whose registers allow fewer work-items
    than roundup's or geodesic's fixed groups would give."""
    cl = runtime._cl()
    program = cl.Program(rt.context, "__kernel void k(__global float *x) "
                                     "{ x[get_global_id(0)] = 1.0f; }").build()
    too_many = 2 * int(rt.device.max_work_group_size)
    buffer = cl.Buffer(rt.context, cl.mem_flags.READ_WRITE, 4 * too_many)

    def work(device):
        if device != "1":
            program.k(rt.queue, (too_many,), (too_many,), buffer)
        return 8

    assert runtime.with_cpu_fallback(work, "gpu", warn=lambda _: None) == 8


def test_other_errors_and_cpu_errors_propagate(fake_devices):
    def bad_input(device):
        raise ValueError("image is empty")

    with pytest.raises(ValueError):
        runtime.with_cpu_fallback(bad_input, None, warn=pytest.fail)

    def cpu_failure(device):
        raise runtime.KernelBuildError("failed")

    with pytest.raises(runtime.KernelBuildError):
        runtime.with_cpu_fallback(cpu_failure, "cpu", warn=pytest.fail)


def test_progress_is_plain_off_a_terminal(monkeypatch):
    stream = io.StringIO()
    clock = iter([0.0, 5.0, 5.0, 5.0])
    monkeypatch.setattr("pixmig_cl.progress.time.monotonic", lambda: next(clock))
    progress = Progress("photo.png", "tiles", stream=stream)
    progress(1, 2)
    progress(2, 2)
    assert stream.getvalue() == "photo.png: 2/2 tiles\n"


def test_progress_off_a_terminal_prints_a_line_every_half_minute(monkeypatch):
    """A long job written to a log said nothing until it ended."""
    stream = io.StringIO()
    clock = iter([0.0, 10.0, 31.0, 40.0, 62.0, 70.0])
    monkeypatch.setattr("pixmig_cl.progress.time.monotonic", lambda: next(clock))
    progress = Progress("big.png", "iterations", stream=stream)
    for done in range(1, 6):
        progress(done, 5)
    assert stream.getvalue().splitlines() == [
        "big.png: 2/5 iterations (40 %, 31 s)", "big.png: 4/5 iterations (80 %, 62 s)",
        "big.png: 5/5 iterations"]


def test_progress_quiet_and_short_work_print_nothing():
    stream = io.StringIO()
    quiet = Progress("a", "tiles", quiet=True, stream=stream)
    quiet(1, 1)
    short = Progress("b", "tiles", stream=stream)
    short(1, 1)  # well under a second
    assert stream.getvalue() == ""


def test_progress_bar_on_a_terminal():
    stream = Terminal()
    progress = Progress("c", "tiles", stream=stream, leave=True)
    progress.start -= 10  # as if it had run for a while
    for done in range(1, 4):
        progress(done, 3)
    assert "3/3" in stream.getvalue() and "c" in stream.getvalue()


def test_one_step_work_prints_no_plain_line(monkeypatch):
    stream = io.StringIO()
    clock = iter([0.0, 5.0])
    monkeypatch.setattr("pixmig_cl.progress.time.monotonic", lambda: next(clock))
    Progress("photo.png", "tiles", stream=stream)(1, 1)
    assert stream.getvalue() == ""


def test_lines_said_during_a_bar_start_on_a_clean_line():
    """`wrote b.png` once landed on the bar's line: ``files: 50%|...| 3/6 [...]wrote``."""
    from pixmig_cl.progress import say

    stream = Terminal()
    progress = Progress("files", "files", stream=stream)
    progress.start -= 10  # drawn at once
    progress(1, 3)
    say("wrote a.png", stream)
    progress(2, 3)
    progress(3, 3)  # closed: the bar goes, the summary has the line to itself
    say("3 written", stream)
    lines = [line.split("\r")[-1] for line in stream.getvalue().split("\n")]
    assert "wrote a.png" in lines and "3 written" in lines, stream.getvalue()
    assert "files" in stream.getvalue()  # the bar was drawn


def test_silent_steps_show_their_time_on_a_terminal(monkeypatch):
    """SLIC reports nothing: `pixmig warp` and `segments` sat silent for 20 s on 16 MP."""
    import sys
    import time

    from pixmig_cl import cli

    stream = Terminal()
    monkeypatch.setattr(sys, "stderr", stream)
    assert cli._while_showing_time("photo.png: segments", False,
                                   lambda: time.sleep(1.4) or 42) == 42
    assert "photo.png: segments" in stream.getvalue() and "00:01" in stream.getvalue()

    def broken():
        raise ValueError("bad image")

    with pytest.raises(ValueError, match="bad image"):
        cli._while_showing_time("x", False, broken)
    assert cli._while_showing_time("x", True, lambda: 7) == 7  # quiet: no thread, no bar


def test_a_bar_keeps_its_clock_running_between_counts(monkeypatch):
    """One long tile sat at "0/1 [00:00<?]" for 14 s: tqdm redraws only when counted."""
    import time

    stream = Terminal()
    progress = Progress("big.png", "tiles", stream=stream)
    progress.start -= 10  # past the delay
    progress(0, 1)
    time.sleep(1.3)  # nothing counted meanwhile
    shown = stream.getvalue()
    progress(1, 1)
    assert "00:01" in shown, shown
    assert progress._closed.is_set() and progress.bar is None


def test_counts_in_parts_of_a_unit_show_as_units(monkeypatch):
    """The lattice strips' bar counts thousandths of a strip and shows strips."""
    stream = io.StringIO()
    clock = iter([0.0, 31.0, 40.0])
    monkeypatch.setattr("pixmig_cl.progress.time.monotonic", lambda: next(clock))
    progress = Progress("pano.png lattice", "strips", stream=stream, per=1000)
    progress(1500, 3000)
    progress(3000, 3000)
    assert stream.getvalue().splitlines() == [
        "pano.png lattice: 1.50/3 strips (50 %, 31 s)", "pano.png lattice: 3/3 strips"]
    monkeypatch.undo()  # the real clock for the bar
    terminal = Terminal()
    bar = Progress("pano.png lattice", "strips", stream=terminal, leave=True, per=1000)
    bar.start -= 10
    bar(1250, 3000)
    bar.bar.refresh()  # tqdm draws at most every 0.1 s by itself
    bar(3000, 3000)
    assert "1.25/3 strips" in terminal.getvalue() and "3.00/3 strips" in terminal.getvalue()


def test_a_lattice_in_strips_shows_each_strips_relaxation(tmp_path, rng, monkeypatch):
    """With several lattice strips the CLI drew only the tiles' bar, which stood
    still for 30-90 s while each later strip relaxed (12000^2 px at 4x)."""
    import sys

    import numpy as np

    from pixmig_cl import cli, progress, tiling
    from pixmig_cl.imagefile import write_image

    monkeypatch.chdir(tmp_path)  # a short label: the bars fit the 80 columns
    source = "tall.png"
    write_image(source, (rng.random((60, 20, 3)) * 255).astype(np.uint8))
    monkeypatch.setattr(tiling.TiledUpsample, "_strip_rows", lambda self, rows: 20)
    monkeypatch.setattr(progress, "DELAY_S", 0.0)
    stream = Terminal()
    monkeypatch.setattr(sys, "stderr", stream)
    assert cli.main(["upsample", source, "out.png", "--scale", "2", "--iterations", "5"]) == 0
    shown = stream.getvalue()
    assert "tall.png lattice:" in shown and "/3 strips" in shown, shown
    assert "tall.png:" in shown and "0/3 [" in shown  # the tiles' bar, whole counts
