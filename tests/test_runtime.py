"""Device choice, ICD registration, and the per-context program cache."""

import dataclasses
import os
import re
import sys
import threading
from pathlib import Path
from types import SimpleNamespace

import pytest

from pixmig_cl import runtime

ROOT = Path(__file__).resolve().parents[1]


def _entry(index, kind, name, units=4):
    return runtime.DeviceEntry(index=index, platform=f"Plat{index}", name=name, kind=kind,
                               compute_units=units, global_mem=1 << 30, max_alloc=1 << 28)


ENTRIES = [_entry(0, "CPU", "pthread-Intel Xeon", 16), _entry(1, "GPU", "NVIDIA H100", 132),
           _entry(2, "GPU", "Intel UHD", 24)]


def test_best_device_prefers_gpu_then_size(monkeypatch):
    monkeypatch.setattr(runtime, "list_devices", lambda: ENTRIES)
    for var in ("PIXMIG_DEVICE", "PYOPENCL_CTX"):
        monkeypatch.delenv(var, raising=False)
    assert runtime.choose_device().name == "NVIDIA H100"


def test_spec_by_index_name_and_kind(monkeypatch):
    monkeypatch.setattr(runtime, "list_devices", lambda: ENTRIES)
    assert runtime.choose_device("0").name == "pthread-Intel Xeon"
    assert runtime.choose_device("uhd").name == "Intel UHD"
    assert runtime.choose_device("cpu").index == 0
    with pytest.raises(runtime.OpenCLUnavailable, match="no OpenCL device matches"):
        runtime.choose_device("radeon")
    with pytest.raises(runtime.OpenCLUnavailable, match="index 7"):
        runtime.choose_device("7")


def test_precedence_option_env_pyopencl_ctx(monkeypatch):
    monkeypatch.setattr(runtime, "list_devices", lambda: ENTRIES)
    monkeypatch.setenv("PYOPENCL_CTX", "2")  # platform 2 = Plat2
    monkeypatch.delenv("PIXMIG_DEVICE", raising=False)
    assert runtime.choose_device().name == "Intel UHD"
    monkeypatch.setenv("PIXMIG_DEVICE", "xeon")
    assert runtime.choose_device().index == 0
    assert runtime.choose_device("h100").index == 1


def test_no_platform_says_what_to_install(monkeypatch):
    monkeypatch.setattr(runtime, "list_devices", lambda: [])
    monkeypatch.setattr(runtime, "_platforms", lambda: [])
    with pytest.raises(runtime.OpenCLUnavailable) as info:
        runtime.choose_device()
    assert 'pip install "pixmig-cl[pocl]"' in str(info.value)


def test_a_platform_without_devices_is_not_told_to_install_one(monkeypatch):
    """PoCL with POCL_DEVICES=nonexist: a platform is there, its devices are not."""
    monkeypatch.setattr(runtime, "list_devices", lambda: [])
    monkeypatch.setattr(runtime, "_platforms",
                        lambda: [SimpleNamespace(name="Portable Computing Language ")])
    monkeypatch.setenv("POCL_DEVICES", "nonexist")
    with pytest.raises(runtime.OpenCLUnavailable) as info:
        runtime.choose_device()
    assert str(info.value) == (
        "the OpenCL platform Portable Computing Language offers no device: "
        "POCL_DEVICES='nonexist' in the environment may rule its devices out "
        "(unset it, or name a kind such as cpu)")
    monkeypatch.delenv("POCL_DEVICES")
    monkeypatch.setattr(runtime, "_platforms",
                        lambda: [SimpleNamespace(name="A"), SimpleNamespace(name="B")])
    assert runtime.no_device_message() == ("the OpenCL platforms A, B offer no device: check "
                                           "their drivers' installation and settings")


def test_nvidia_icd_registered_in_private_folder(monkeypatch, tmp_path):
    vendors = tmp_path / "vendors"
    vendors.mkdir()
    (vendors / "pocl.icd").write_text("libpocl.so.2\n")
    monkeypatch.delenv("OCL_ICD_VENDORS", raising=False)
    monkeypatch.delenv("OCL_ICD_FILENAMES", raising=False)
    monkeypatch.setattr(runtime.ctypes, "CDLL", lambda name: object())
    monkeypatch.setattr(runtime.tempfile, "gettempdir", lambda: str(tmp_path))
    folder = runtime.register_container_nvidia_icd(vendors)
    assert folder is not None and folder.is_dir()
    assert runtime.os.environ["OCL_ICD_VENDORS"] == str(folder)  # a folder, not a file
    assert (folder / "nvidia.icd").read_text().strip() == "libnvidia-opencl.so.1"
    assert (folder / "pocl.icd").read_text() == "libpocl.so.2\n"


def test_nvidia_icd_folder_is_private(monkeypatch, tmp_path):
    """The loader loads whatever library a folder's .icd files name: a planted file
    must not survive, our own folder is closed to others (older versions made it
    0755), and a link is not followed."""
    vendors = tmp_path / "vendors"
    vendors.mkdir()
    monkeypatch.delenv("OCL_ICD_VENDORS", raising=False)
    monkeypatch.delenv("OCL_ICD_FILENAMES", raising=False)
    monkeypatch.setattr(runtime.ctypes, "CDLL", lambda name: object())
    monkeypatch.setattr(runtime.tempfile, "gettempdir", lambda: str(tmp_path))
    shared = tmp_path / f"pixmig-cl-icd-{os.getuid()}"
    shared.mkdir()
    shared.chmod(0o777)
    (shared / "zz-planted.icd").write_text("/tmp/evil.so\n")
    assert runtime.register_container_nvidia_icd(vendors) == shared
    assert shared.stat().st_mode & 0o777 == 0o700
    assert sorted(p.name for p in shared.iterdir()) == ["nvidia.icd"]
    monkeypatch.delenv("OCL_ICD_VENDORS")
    for p in shared.iterdir():
        p.unlink()
    shared.rmdir()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shared.symlink_to(elsewhere)  # someone's link to a folder they control
    folder = runtime.register_container_nvidia_icd(vendors)
    assert folder not in (shared, elsewhere) and folder.stat().st_mode & 0o077 == 0
    assert list(elsewhere.iterdir()) == []
    monkeypatch.delenv("OCL_ICD_VENDORS")
    shared.unlink()
    (shared / "planted.icd").mkdir(parents=True)  # cannot be unlinked as a file
    folder = runtime.register_container_nvidia_icd(vendors)
    assert folder != shared and (folder / "nvidia.icd").is_file()


def test_nvidia_icd_left_alone_when_named_or_absent(monkeypatch, tmp_path):
    monkeypatch.delenv("OCL_ICD_VENDORS", raising=False)
    monkeypatch.delenv("OCL_ICD_FILENAMES", raising=False)
    vendors = tmp_path / "vendors"
    vendors.mkdir()
    (vendors / "nvidia.icd").write_text("libnvidia-opencl.so.1\n")
    monkeypatch.setattr(runtime.ctypes, "CDLL", lambda name: object())
    assert runtime.register_container_nvidia_icd(vendors) is None

    def missing(name):
        raise OSError("not found")

    (vendors / "nvidia.icd").unlink()
    monkeypatch.setattr(runtime.ctypes, "CDLL", missing)
    assert runtime.register_container_nvidia_icd(vendors) is None
    assert "OCL_ICD_VENDORS" not in runtime.os.environ


def test_kernels_are_built_once_and_reused(rt):
    first = rt.kernel("sobel.cl", "sobel_gradient", ("-DCHANNELS=3",))
    again = rt.kernel("sobel.cl", "sobel_gradient", ("-DCHANNELS=3",))
    other = rt.kernel("sobel.cl", "sobel_gradient", ("-DCHANNELS=1",))
    assert first is again and other is not first
    assert runtime.get_runtime() is rt


def test_build_error_carries_log_and_options(rt, monkeypatch):
    monkeypatch.setattr(runtime, "kernel_source",
                        lambda name: "__kernel void broken(__global float *x) { x[0] = y; }")
    with pytest.raises(runtime.KernelBuildError) as info:
        rt.kernel("broken.cl", "broken", ("-DMARKER=1",))
    message = str(info.value)
    assert "-DMARKER=1" in message and "broken.cl" in message
    assert re.search(r"undeclared identifier|error", message)


def test_every_loaded_kernel_file_exists():
    loaded = set()
    for source in (ROOT / "pixmig_cl").glob("*.py"):
        loaded |= set(re.findall(r'"([a-z_]+\.cl)"', source.read_text()))
    shipped = {p.name for p in (ROOT / "kernels").glob("*.cl")}
    assert loaded and loaded <= shipped
    for name in loaded:
        source = runtime.kernel_source(name)
        assert '#include "' not in source
        assert (ROOT / "kernels" / name).read_text().split("\n", 1)[0] in source


def test_includes_are_expanded():
    expanded = runtime.kernel_source("interpolate.cl")
    assert runtime.kernel_source("store.h") in expanded
    assert (ROOT / "kernels" / "builtins.h").read_text() in expanded


# OpenCL built-ins that PoCL compiles as calls into its library (not inlined):
# kernels use the operators and clang builtins of kernels/builtins.h instead.
_LIBRARY_CALLS = re.compile(r"(?<![A-Za-z_0-9.])(min|max|clamp|fmin|fmax|fma|sqrt|fabs|floor|ceil"
                            r"|vload[0-9]+|vstore[0-9]+|select)\s*\(")


def test_kernels_avoid_pocl_library_calls():
    offenders = []
    for path in sorted((ROOT / "kernels").glob("*.[ch]*")):
        lines = path.read_text().split("\n")
        in_fallback = False
        for number, line in enumerate(lines, 1):
            # builtins.h's #else branch is the standard spelling for non-clang compilers.
            if path.name == "builtins.h" and line.startswith("#else"):
                in_fallback = True
            if path.name == "builtins.h" and line.startswith("#endif"):
                in_fallback = False
            code = line.split("//", 1)[0]
            if not in_fallback and _LIBRARY_CALLS.search(code):
                offenders.append(f"{path.name}:{number}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


def test_platform_device_spec_and_mismatch_kind(monkeypatch):
    monkeypatch.setattr(runtime, "list_devices", lambda: ENTRIES)
    assert runtime.choose_device("1:0").name == "NVIDIA H100"  # platform 1, its device 0
    with pytest.raises(runtime.DeviceNotFound, match="device '5:0' names no platform"):
        runtime.choose_device("5:0")
    monkeypatch.setenv("PYOPENCL_CTX", "9")
    monkeypatch.delenv("PIXMIG_DEVICE", raising=False)
    with pytest.raises(runtime.DeviceNotFound, match="PYOPENCL_CTX='9'"):
        runtime.choose_device()
    # Three fields: said so, not "no device matches '0:0'", which one does.
    monkeypatch.setenv("PYOPENCL_CTX", "0:0:0")
    with pytest.raises(runtime.DeviceNotFound) as info:
        runtime.choose_device()
    assert str(info.value).startswith("PYOPENCL_CTX='0:0:0' has too many fields")


def test_device_is_chosen_afresh_on_every_call(monkeypatch):
    """An explicit device (or a CPU fallback) does not stick to later calls."""
    monkeypatch.setattr(runtime, "list_devices", lambda: ENTRIES)
    monkeypatch.setattr(runtime, "_runtimes", {})
    monkeypatch.setattr(runtime, "Runtime", lambda entry: ("runtime of", entry.name))
    for var in ("PIXMIG_DEVICE", "PYOPENCL_CTX"):
        monkeypatch.delenv(var, raising=False)
    assert runtime.get_runtime("cpu") == ("runtime of", "pthread-Intel Xeon")
    assert runtime.get_runtime() == ("runtime of", "NVIDIA H100")
    monkeypatch.setenv("PIXMIG_DEVICE", "uhd")
    assert runtime.get_runtime() == ("runtime of", "Intel UHD")
    assert runtime.get_runtime("cpu") is runtime.get_runtime("0")  # one runtime per device
    assert len(runtime._runtimes) == 3


def test_each_thread_gets_its_own_kernel_objects(rt):
    """Setting a shared kernel's arguments from two threads launched one thread's
    kernel with the other's buffers (wrong pictures, or a crash)."""
    import threading

    found = []
    thread = threading.Thread(target=lambda: found.append(
        rt.kernel("sobel.cl", "sobel_gradient", ("-DCHANNELS=3",))))
    thread.start()
    thread.join()
    here = rt.kernel("sobel.cl", "sobel_gradient", ("-DCHANNELS=3",))
    assert found[0] is not here and found[0].program.int_ptr == here.program.int_ptr


def test_calls_from_two_threads_at_once_give_their_own_results():
    import sys
    import threading

    import numpy as np

    import pixmig_cl

    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (24, 24, 3), dtype=np.uint8),
              rng.integers(0, 256, (16, 40), dtype=np.uint8)]
    expected = [pixmig_cl.migrate_lattice(image, 3) for image in images]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)  # switch threads often, as a loaded machine would
    try:
        for _ in range(40):
            results = [None, None]

            def work(k):
                results[k] = pixmig_cl.migrate_lattice(images[k], 3)

            threads = [threading.Thread(target=work, args=(k,)) for k in (0, 1)]
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
            for result, reference in zip(results, expected):
                assert result is not None and np.array_equal(result, reference)
    finally:
        sys.setswitchinterval(interval)


def test_device_errors_name_their_source(monkeypatch):
    """A forgotten PIXMIG_DEVICE once gave only "no OpenCL device matches 'amd'"."""
    monkeypatch.setattr(runtime, "list_devices", lambda: ENTRIES)
    monkeypatch.delenv("PYOPENCL_CTX", raising=False)
    monkeypatch.setenv("PIXMIG_DEVICE", "amd")
    with pytest.raises(runtime.DeviceNotFound,
                       match=r"^PIXMIG_DEVICE='amd' \(from the environment\): no OpenCL device"):
        runtime.choose_device()
    monkeypatch.setenv("PIXMIG_DEVICE", "7")
    with pytest.raises(runtime.DeviceNotFound, match=r"there are 3 \(0 to 2\)"):
        runtime.choose_device()
    monkeypatch.delenv("PIXMIG_DEVICE")
    with pytest.raises(runtime.DeviceNotFound,
                       match=r"device '1:3': platform 1 \(Plat1\) has no device 3, only 1"):
        runtime.choose_device("1:3")
    monkeypatch.setenv("PYOPENCL_CTX", "0:zzz")
    with pytest.raises(runtime.DeviceNotFound,
                       match=r"^PYOPENCL_CTX='0:zzz' \(from the environment\): no OpenCL"):
        runtime.choose_device()
    monkeypatch.delenv("PYOPENCL_CTX")
    from pixmig_cl.checks import ParameterError

    with pytest.raises(ParameterError, match="device must be an index"):
        runtime.choose_device(0.0)


def test_builds_ask_for_ieee_division_where_the_device_offers_it(rt):
    cl = runtime._cl()
    offered = bool(rt.device.single_fp_config & cl.device_fp_config.CORRECTLY_ROUNDED_DIVIDE_SQRT)
    assert ("-cl-fp32-correctly-rounded-divide-sqrt" in rt.base_options) == offered
    assert rt.base_options[0] == "-cl-std=CL1.2"
    kernel = rt.kernel("sobel.cl", "sobel_gradient", ("-DCHANNELS=1",))
    assert "-cl-fp32-correctly-rounded-divide-sqrt" in kernel.program.get_build_info(
        rt.device, cl.program_build_info.OPTIONS) or not offered


def test_pocl_builds_use_the_inline_builtins(rt):
    """kernels/builtins.h: PoCL gets clang's builtins (its library calls are slow and
    stop vectorisation); other compilers keep the standard functions."""
    on_pocl = "portable computing language" in rt.device.platform.name.lower()
    assert ("-DPIXMIG_POCL" in rt.base_options) == on_pocl
    source = (Path(__file__).resolve().parents[1] / "kernels" / "builtins.h").read_text()
    assert "#if defined(__clang__) && defined(PIXMIG_POCL)" in source


def test_launches_use_one_work_group_shape(rt):
    """PoCL compiles a kernel once per work-group size: left to it, every new image or
    tile size was a new compile (1.8 s for an upsample of a size not seen before)."""
    from pixmig_cl import stages

    group = stages.LAUNCH_GROUP
    assert stages.launch(rt, 100, 7) == ((2 * group, 7), (group, 1))
    assert stages.launch(rt, group, 1) == ((group, 1), (group, 1))
    assert stages.launch(rt, 0, 0) == ((group, 1), (group, 1))
    assert stages.launch(rt, 3 * group + 1) == ((4 * group,), (group,))
    small = SimpleNamespace(group_limit=group // 2)
    assert stages.launch(small, 100, 7) == ((100, 7), None)
    assert stages.launch(small, 100) == ((100,), None)


def test_the_group_limit_follows_each_kernel_built(rt):
    """A GPU kernel that needs many registers may take fewer work-items than the
    device's largest group; launch() must then leave the group to the device."""
    cl = runtime._cl()
    kernel = rt.kernel("sobel.cl", "sobel_gradient", ("-DCHANNELS=3",))
    own = kernel.get_work_group_info(cl.kernel_work_group_info.WORK_GROUP_SIZE, rt.device)
    assert rt.group_limit <= min(own, rt.device.max_work_group_size)


def test_a_kernel_with_a_small_group_limit_lowers_the_runtimes(monkeypatch):
    """The limit is taken from the kernel when it is created, before its first launch."""
    rt = runtime.Runtime(runtime.choose_device("cpu"))
    real = runtime._cl()

    class SmallKernel:
        def __init__(self, program, name):
            self.inner = real.Kernel(program, name)

        def get_work_group_info(self, what, device):
            return 16 if what == real.kernel_work_group_info.WORK_GROUP_SIZE else (0, 0, 0)

    monkeypatch.setattr(runtime, "_cl", lambda: SimpleNamespace(
        Kernel=SmallKernel, kernel_work_group_info=real.kernel_work_group_info,
        Program=real.Program, RuntimeError=real.RuntimeError))
    rt.kernel("sobel.cl", "sobel_gradient", ("-DCHANNELS=1",))
    assert rt.group_limit == 16
    from pixmig_cl import stages
    assert stages.launch(rt, 100, 7) == ((100, 7), None)


@pytest.mark.parametrize("rows, local, work, budget", [
    (70, (16, 1), 9, 16 * 9 * 5),       # bands of 5 rows and a last one of 0 < 5
    (64, (8, 8), 40, 8 * 40 * 20),      # 20 rows round down to 16, whole groups
    (64, (8, 8), 40, 1),                # less than one group row: one group row a band
    (12, None, 3, 1 << 40),             # all in one launch
])
def test_bands_cover_every_row_once_in_whole_groups(monkeypatch, rows, local, work, budget):
    from pixmig_cl import stages

    cols = 16 if local is None or local[0] == 16 else 8
    launches = []

    def kernel(queue, grid, group, *args, global_offset):
        assert group == local and args == ("a", 2)
        launches.append((global_offset[1], grid[1]))
        assert global_offset[0] == 0 and grid[0] == cols

    monkeypatch.setattr(stages, "band_work", lambda rt: budget)
    fake = SimpleNamespace(queue=SimpleNamespace(flush=lambda: None))
    stages.enqueue_in_bands(fake, kernel, (cols, rows), local, ("a", 2), work_per_item=work)
    covered = [row for first, count in launches for row in range(first, first + count)]
    assert covered == list(range(rows))
    step = 1 if local is None else local[1]
    for first, count in launches:
        assert first % step == 0 and count % step == 0 or first + count == rows
        assert count * cols * work <= budget or count == step
    assert (len(launches) == 1) == (budget >= rows * cols * work)


def _launches_with_a_small_kernel(monkeypatch, small, jobs, rt):
    """Run `jobs` on CPU runtime `rt`, its kernels created anew (its programs kept), where
    those named in `small` report a limit of 32 work-items; returns every launch as
    (kernel name, local size)."""
    real = runtime._cl()
    launches = []

    class Kernel:
        def __init__(self, program, name):
            self.kernel, self.name = real.Kernel(program, name), name

        def get_work_group_info(self, what, device):
            if what == real.kernel_work_group_info.WORK_GROUP_SIZE and self.name in small:
                return 32
            return self.kernel.get_work_group_info(what, device)

        def __getattr__(self, attribute):  # set_arg, set_args, ...
            return getattr(self.kernel, attribute)

        def __call__(self, queue, grid, local, *args, **kwargs):
            launches.append((self.name, local))
            return self.kernel(queue, grid, local, *args, **kwargs)

    def enqueue(queue, kernel, grid, local, *args, **kwargs):
        launches.append((kernel.name, local))
        return real.enqueue_nd_range_kernel(queue, kernel.kernel, grid, local, *args, **kwargs)

    module = SimpleNamespace(**{name: getattr(real, name) for name in dir(real)
                                if not name.startswith("__")})
    module.Kernel, module.enqueue_nd_range_kernel = Kernel, enqueue
    original = runtime._cl
    for imported in [m for name, m in sys.modules.items() if name.startswith("pixmig_cl")]:
        if getattr(imported, "_cl", None) is original:  # and `from .runtime import _cl`
            monkeypatch.setattr(imported, "_cl", lambda: module)
    rt.group_limit = int(rt.device.max_work_group_size)
    rt._threads = threading.local()  # no kernel objects: each is created, and its limit read
    monkeypatch.setitem(runtime._runtimes, rt.entry, rt)
    for job in jobs:
        job()
    return launches


def _small_jobs():
    import numpy as np

    import pixmig_cl

    rows, cols = np.mgrid[:36, :40]
    disk = (rows - 18) ** 2 + (cols - 20) ** 2 < 144
    image = np.dstack([disk * 150 + 50, cols * 6, rows * 7]).astype(np.uint8)
    return {"migrate": lambda: pixmig_cl.upsample(image, 2, device="cpu"),
            "roundup": lambda: pixmig_cl.upsample(image, 2, method="roundup", device="cpu"),
            "warp": lambda: pixmig_cl.warp(image, seed=1, segment_size=12, device="cpu")}


def test_no_launch_asks_more_than_its_kernels_group_limit(monkeypatch):
    """A GPU kernel short of registers may take fewer than 64 work-items.  The limit is
    read when a kernel is created, so no launch may size its group before that: each
    kernel in turn reports 32, and every launch of it must then ask for 32 at most."""
    import numpy as np

    jobs = _small_jobs()
    rt = runtime.Runtime(runtime.choose_device("cpu"))
    users = {}
    for job_name, job in jobs.items():
        with monkeypatch.context() as patch:
            for name, _ in _launches_with_a_small_kernel(patch, set(), [job], rt):
                users.setdefault(name, job_name)
    assert len(users) > 20
    for name, job_name in sorted(users.items()):
        with monkeypatch.context() as patch:
            launches = _launches_with_a_small_kernel(patch, {name}, [jobs[job_name]], rt)
        asked = {local for launched, local in launches if launched == name}
        assert all(local is None or np.prod(local) <= 32 for local in asked), (name, asked)


def test_bands_are_for_gpus_only(rt):
    """A CPU has no display watchdog, and bands cost it load balance: one launch there."""
    from pixmig_cl import stages

    gpu = SimpleNamespace(entry=SimpleNamespace(kind="GPU"))
    assert stages.band_work(gpu) == stages.BAND_WORK
    assert stages.band_work(SimpleNamespace(entry=SimpleNamespace(kind="CPU"))) is None
    launches = []
    stages.enqueue_in_bands(SimpleNamespace(entry=SimpleNamespace(kind="CPU"), queue=None),
                            lambda queue, grid, local, *args, **kwargs: launches.append(
                                (grid, kwargs)), (64, 1 << 20), (64, 1), (), 1 << 20)
    assert launches == [((64, 1 << 20), {})]


def test_finish_waits_for_the_queue_yet_a_signal_stops_it(rt):
    """Runtime.finish polls the queue, so Python's signal handlers run while the
    device works: Ctrl-C or `timeout` stop a one-tile job at once, not when the
    tile ends.  The queue is held by a user event; SIGALRM's handler raises."""
    import signal
    import time

    cl = runtime._cl()
    gate = cl.UserEvent(rt.context)
    cl.enqueue_marker(rt.queue, wait_for=[gate])
    rt.queue.flush()
    safety = threading.Timer(5.0, gate.set_status, (cl.command_execution_status.COMPLETE,))
    safety.start()  # without polling the wait would last until this opens the gate

    def stop(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, stop)
    start = time.monotonic()
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.2)
        with pytest.raises(KeyboardInterrupt):
            rt.finish()
        assert time.monotonic() - start < 2.0
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        safety.cancel()
        if gate.command_execution_status != cl.command_execution_status.COMPLETE:
            gate.set_status(cl.command_execution_status.COMPLETE)
    rt.finish()  # the gate is open: the queue drains and finish returns


@pytest.mark.parametrize("spec", ["", "  "])
def test_an_empty_device_name_is_refused_not_taken_as_the_default(spec):
    from pixmig_cl.checks import ParameterError

    with pytest.raises(ParameterError, match="device must name a device"):
        runtime.choose_device(spec)


def test_a_negative_device_index_is_refused_as_an_index():
    # It said "no OpenCL device matches '-1'", as if -1 were a name.
    import pixmig_cl
    from pixmig_cl.checks import ParameterError

    with pytest.raises(ParameterError, match="device index must be 0 or more .*got -1"):
        pixmig_cl.upsample([[0.0, 1.0], [1.0, 0.0]], 2, device=-1)


def test_a_blank_pixmig_device_counts_as_unset(monkeypatch):
    monkeypatch.delenv("PYOPENCL_CTX", raising=False)
    monkeypatch.setenv("PIXMIG_DEVICE", "  ")
    assert runtime.choose_device() == max(runtime.list_devices(), key=runtime._score)


def test_host_memory_the_device_writes_is_held_until_finish(rt):
    """A stop unwinds the frames owning a host_output array while its kernel may
    still write into it; the runtime holds the array until the queue is done."""
    import gc
    import weakref

    import numpy as np

    from pixmig_cl import stages

    host, buffer = stages.host_output(rt, (8, 8), np.float32)
    watch = weakref.ref(host)
    del host, buffer
    gc.collect()
    assert watch() is not None  # held: a kernel might still be writing into it
    rt.finish()
    gc.collect()
    assert watch() is None      # the queue is done: released


def test_a_platform_whose_device_query_fails_offers_none(monkeypatch):
    import pyopencl as cl

    def refuse():
        raise cl.Error("clGetDeviceIDs failed: DEVICE_NOT_FOUND")

    monkeypatch.setattr(runtime, "_platforms",
                        lambda: [SimpleNamespace(name="Broken", get_devices=refuse)])
    assert runtime.list_devices() == []


def test_groups_fit_the_devices_work_item_sizes(monkeypatch):
    """A device may take 1024 work-items a group yet only 1 in its second dimension
    (CL_DEVICE_MAX_WORK_ITEM_SIZES 1024 x 1 x 1, as some CPU drivers report): an
    8 x 8 group there is refused.  Every launch then fits, and gives the same picture."""
    import numpy as np

    import pixmig_cl
    from pixmig_cl import geodesic_filter

    # The per-pixel geodesic kernel and its 8 x 8 group (a CPU runs the block kernel).
    monkeypatch.setattr(geodesic_filter, "_use_block_kernel", lambda *args: False)
    jobs = _small_jobs()
    image = np.dstack(np.mgrid[:20, :24] * 9 + 20).astype(np.uint8)[..., [0, 1, 1]]
    geodesic = lambda: pixmig_cl.upsample(image, 2, method="geodesic",  # noqa: E731
                                          device="cpu")
    want = geodesic()
    rt = runtime.Runtime(runtime.choose_device("cpu"))
    rt.item_limits = (1024, 1, 1)
    got = []
    # migrate's launches (most kernels) and the geodesic's 8 x 8 group: roundup and the
    # warp launch as migrate does, and would only add their cold builds to the suite.
    launches = _launches_with_a_small_kernel(monkeypatch, set(),
                                             [jobs["migrate"], lambda: got.append(geodesic())],
                                             rt)
    asked = {(name, local) for name, local in launches if local is not None}
    assert any(name == "geodesic" for name, _ in asked)
    assert all(all(n <= limit for n, limit in zip(local, rt.item_limits))
               for _, local in asked), sorted(asked)
    np.testing.assert_array_equal(got[0], want)


def test_a_discrete_gpu_comes_before_an_integrated_one_and_a_cpu_before_an_fpga(monkeypatch):
    """Compute units do not compare across vendors (Intel counts EUs, NVIDIA SMs): an
    Iris Xe's 96 beat an RTX 4060's 24.  oneAPI's FPGA emulator (an ACCELERATOR) was
    chosen over the CPU."""
    for var in ("PIXMIG_DEVICE", "PYOPENCL_CTX"):
        monkeypatch.delenv(var, raising=False)
    iris = dataclasses.replace(_entry(0, "GPU", "Intel Iris Xe", 96), integrated=True)
    rtx = _entry(1, "GPU", "NVIDIA RTX 4060 Laptop GPU", 24)
    monkeypatch.setattr(runtime, "list_devices", lambda: [iris, rtx])
    assert runtime.choose_device().name.startswith("NVIDIA")
    monkeypatch.setattr(runtime, "list_devices", lambda: [iris])
    assert runtime.choose_device().name == "Intel Iris Xe"
    fpga = _entry(0, "ACCELERATOR", "Intel FPGA Emulation Device", 16)
    cpu = _entry(1, "CPU", "pthread-Intel Core", 8)
    monkeypatch.setattr(runtime, "list_devices", lambda: [fpga, cpu])
    assert runtime.choose_device().kind == "CPU"
    assert runtime.choose_device("fpga").kind == "ACCELERATOR"  # where named


def test_a_device_that_cannot_build_the_kernels_is_never_chosen_unless_named(monkeypatch):
    """OpenCL C 1.1 only (Mesa Clover), no compiler (FPGA boards): every build would fail."""
    for var in ("PIXMIG_DEVICE", "PYOPENCL_CTX"):
        monkeypatch.delenv(var, raising=False)
    old = SimpleNamespace(available=True, compiler_available=True,
                          opencl_c_version="OpenCL C 1.1 Mesa")
    assert "OpenCL C 1.1" in runtime._unusable(old) and "1.2" in runtime._unusable(old)
    board = SimpleNamespace(available=True, compiler_available=False,
                            opencl_c_version="OpenCL C 1.2")
    assert "no OpenCL C compiler" in runtime._unusable(board)
    for fine in ("OpenCL C 1.2 pocl", "OpenCL C 3.0 ", "something else"):
        assert runtime._unusable(SimpleNamespace(opencl_c_version=fine)) == ""  # unanswered: fine
    clover = dataclasses.replace(_entry(0, "GPU", "AMD Radeon (Clover)", 64),
                                 unusable=runtime._unusable(old))
    cpu = _entry(1, "CPU", "pthread-Intel Core", 8)
    monkeypatch.setattr(runtime, "list_devices", lambda: [clover, cpu])
    assert runtime.choose_device().kind == "CPU"
    with pytest.raises(runtime.OpenCLUnavailable,
                       match=r"Plat0 / AMD Radeon \(Clover\) cannot run pixmig: it offers "
                             r"OpenCL C 1.1.*--device"):
        runtime.get_runtime("clover")


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork")
def test_a_child_forked_after_opencl_started_is_told_to_spawn():
    """multiprocessing's default 'fork' pool after any pixmig call hung for ever in
    the child's first wait: PoCL's threads do not survive a fork."""
    import select

    runtime.get_runtime("cpu")  # OpenCL started in this process
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: Python only, no OpenCL call can get through
        try:
            try:
                runtime.get_runtime("cpu")
                os.write(write_end, b"no error")
            except runtime.OpenCLUnavailable as error:
                os.write(write_end, str(error).encode())
        finally:
            os._exit(0)
    os.close(write_end)
    try:
        ready, _, _ = select.select([read_end], [], [], 60)
        said = os.read(read_end, 4096).decode() if ready else "the child hung"
    finally:
        os.close(read_end)
        os.waitpid(pid, 0)
    assert said == runtime.FORKED_MESSAGE, said
    assert "multiprocessing.get_context('spawn')" in said
