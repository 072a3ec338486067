"""OpenCL runtime: device choice, one context and queue per process, and
programs built once per context with their kernels reused.

Everything that touches platform discovery lives here, so that the choice of
device is made in exactly one place.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import hashlib
import numbers
import os
import re
import signal
import stat
import sys
import tempfile
import threading
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .checks import ParameterError, keyword_checked

INSTALL_HINT = 'no OpenCL platform found: install one with pip install "pixmig-cl[pocl]"'
_NVIDIA_LIBRARY = "libnvidia-opencl.so.1"
_SYSTEM_VENDORS = Path("/etc/OpenCL/vendors")


class OpenCLUnavailable(RuntimeError):
    """No OpenCL platform or no device that matches the request."""


class DeviceNotFound(OpenCLUnavailable, ParameterError):
    """A device spec (``--device``, ``PIXMIG_DEVICE``, ``PYOPENCL_CTX``) that matches nothing.

    A ParameterError too, like every other bad keyword (``device=``).
    """


class KernelBuildError(RuntimeError):
    """An OpenCL program failed to build; carries the log and the options."""


def register_container_nvidia_icd(vendors_dir: Path = _SYSTEM_VENDORS) -> Path | None:
    """Make an NVIDIA driver that ships without its ICD file visible.

    Containers often carry ``libnvidia-opencl.so.1`` but no
    ``/etc/OpenCL/vendors/nvidia.icd``.  If the library loads and no ICD
    names it, write a private vendors folder holding an ``nvidia.icd`` plus
    the system's own ICD files, and point ``OCL_ICD_VENDORS`` at the folder
    (a folder, not a file, so PoCL and the rest stay visible).  Must run
    before the first OpenCL call.  Returns the folder, or None if nothing
    was needed.
    """
    if "OCL_ICD_VENDORS" in os.environ or "OCL_ICD_FILENAMES" in os.environ:
        return None
    existing = sorted(vendors_dir.glob("*.icd")) if vendors_dir.is_dir() else []
    for icd in existing:
        try:
            if "nvidia" in icd.read_text().lower():
                return None
        except OSError:
            continue
    try:
        ctypes.CDLL(_NVIDIA_LIBRARY)
    except OSError:
        return None
    folder = _private_folder(Path(tempfile.gettempdir()) / f"pixmig-cl-icd-{os.getuid()}")
    try:
        for planted in folder.glob("*.icd"):  # only the files written here are loaded
            planted.unlink()
    except OSError:  # a folder named x.icd, say: start afresh rather than fail
        folder = _fresh_private_folder()
    for icd in existing:
        (folder / icd.name).write_text(icd.read_text())
    (folder / "nvidia.icd").write_text(_NVIDIA_LIBRARY + "\n")
    os.environ["OCL_ICD_VENDORS"] = str(folder)
    return folder


def _private_folder(folder: Path) -> Path:
    """`folder` as ours alone (mode 0700); a fresh private one if someone else owns it.

    The ICD loader loads every library the folder's files name, so a folder in
    /tmp that someone else made, or a link, must not be used.  Our own folder
    (older versions made it 0755) is closed to others first; the caller then
    removes every .icd file in it.  A fresh folder is removed at exit.
    """
    try:
        folder.mkdir(mode=0o700)
    except FileExistsError:
        pass
    info = os.lstat(folder)
    if stat.S_ISDIR(info.st_mode) and info.st_uid == os.getuid():
        if info.st_mode & 0o077:
            os.chmod(folder, 0o700)
        return folder
    return _fresh_private_folder()


def _fresh_private_folder() -> Path:
    """A new mode-0700 folder in the temporary directory, removed at exit."""
    import atexit
    import shutil

    fresh = Path(tempfile.mkdtemp(prefix="pixmig-cl-icd-"))
    atexit.register(shutil.rmtree, fresh, ignore_errors=True)
    return fresh


_icd_checked = False


def _cl():
    """pyopencl, imported after the container ICD check (done once per process)."""
    global _icd_checked
    if not _icd_checked:
        register_container_nvidia_icd()
        _icd_checked = True
    import pyopencl

    return pyopencl


@dataclass(frozen=True)
class DeviceEntry:
    index: int
    platform: str
    name: str
    kind: str
    compute_units: int
    global_mem: int
    max_alloc: int
    #: Shares host memory (an integrated GPU); compute units do not compare across
    #: vendors (Intel counts EUs, NVIDIA SMs), so a discrete GPU is preferred first.
    integrated: bool = False
    #: Why pixmig cannot run on it ("" where it can): never chosen unless named.
    unusable: str = ""

    @property
    def label(self) -> str:
        return f"{self.platform} / {self.name}"


# An ACCELERATOR (FPGA boards, oneAPI's FPGA emulator) only where named: boards have no
# online compiler, and the emulator is a slow CPU runtime.
_KIND_SCORE = {"GPU": 3, "CPU": 2, "ACCELERATOR": 1}


def _device_kind(device) -> str:
    cl = _cl()
    for name in ("GPU", "ACCELERATOR", "CPU"):
        if device.type & getattr(cl.device_type, name):
            return name
    return "OTHER"


#: Whether this process has asked OpenCL for its platforms, and whether it is a
#: child forked after that: a driver's threads and locks (PoCL's) do not survive a
#: fork, and such a child hung for ever in its first wait for the device.
_opencl_started = False
_forked_after_start = False

FORKED_MESSAGE = (
    "OpenCL was set up in this process before it was forked (os.fork, or "
    "multiprocessing's default 'fork' start method on Linux), and its driver does not "
    "survive a fork: the child would hang; start the workers with "
    "multiprocessing.get_context('spawn') (concurrent.futures.ProcessPoolExecutor("
    "mp_context=...)), or fork before the first pixmig_cl call")


def _after_fork_in_child():
    global _forked_after_start
    _forked_after_start = _forked_after_start or _opencl_started


if hasattr(os, "register_at_fork"):  # POSIX
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _platforms():
    global _opencl_started
    if _forked_after_start:
        raise OpenCLUnavailable(FORKED_MESSAGE)
    cl = _cl()
    _opencl_started = True
    try:
        return cl.get_platforms()
    except cl.Error:  # the ICD loader reports "no platform" as an error
        return []


def no_device_message() -> str:
    """Why `list_devices` is empty, and what to do: no platform, or platforms
    with no device (a driver's settings, such as PoCL's POCL_DEVICES)."""
    names = [platform.name.strip() for platform in _platforms()]
    if not names:
        return INSTALL_HINT
    which = (f"the OpenCL platform {names[0]} offers" if len(names) == 1
             else f"the OpenCL platforms {', '.join(names)} offer")
    setting = os.environ.get("POCL_DEVICES")
    hint = (f"POCL_DEVICES={setting!r} in the environment may rule its devices out "
            "(unset it, or name a kind such as cpu)" if setting is not None
            else "check " + ("its driver's" if len(names) == 1 else "their drivers'")
            + " installation and settings")
    return f"{which} no device: {hint}"


def _all_devices():
    cl = _cl()
    found = []
    for platform in _platforms():
        try:
            with _keeping_sigterm_handler():  # PoCL takes the signals over here already
                devices = platform.get_devices()
        except cl.Error:
            continue
        for device in devices:
            found.append((platform, device))
    return found


@keyword_checked
def list_devices() -> list[DeviceEntry]:
    """Every OpenCL device of every platform, in the order of their flat indices.

    Returns
    -------
    list of DeviceEntry
        ``index`` is what ``--device N`` and `choose_device` accept.
    """
    entries = []
    for index, (platform, device) in enumerate(_all_devices()):
        entries.append(DeviceEntry(
            index=index, platform=platform.name.strip(), name=device.name.strip(),
            kind=_device_kind(device), compute_units=device.max_compute_units,
            global_mem=device.global_mem_size, max_alloc=device.max_mem_alloc_size,
            integrated=_query(device, "host_unified_memory", False),
            unusable=_unusable(device)))
    return entries


def _query(device, name: str, default):
    """A device property, or `default` where the driver does not answer (a query
    deprecated or never implemented)."""
    try:
        return getattr(device, name)
    except Exception:  # noqa: BLE001 - pyopencl raises its own and LogicError kinds
        return default


def _unusable(device) -> str:
    """Why the kernels cannot be built or run on `device`; "" where they can."""
    if not _query(device, "available", True):
        return "the driver says it is not available"
    if not _query(device, "compiler_available", True):
        return "it has no OpenCL C compiler (an offline-compiled FPGA board?)"
    version = re.match(r"\s*OpenCL C (\d+)\.(\d+)", str(_query(device, "opencl_c_version", "")))
    if version and (int(version[1]), int(version[2])) < (1, 2):
        return f"it offers {version[0].strip()}, and pixmig's kernels need OpenCL C 1.2"
    return ""


def _match(spec: str, entries: list[DeviceEntry]) -> DeviceEntry:
    spec = spec.strip()
    if spec.isdigit():
        index = int(spec)
        if index < len(entries):
            return entries[index]
        raise DeviceNotFound(
            f"device index {index} does not exist; "
            + ("there is 1 (index 0)" if len(entries) == 1
               else f"there are {len(entries)} (0 to {len(entries) - 1})")
            + ", listed by `pixmig devices` or pixmig_cl.list_devices()")
    lowered = spec.lower()
    hits = [e for e in entries if lowered in e.label.lower() or lowered == e.kind.lower()]
    if not hits:
        names = ", ".join(e.label for e in entries)
        raise DeviceNotFound(f"no OpenCL device matches {spec!r}; available: {names}")
    return max(hits, key=_score)


def _score(entry: DeviceEntry):
    return (not entry.unusable, _KIND_SCORE.get(entry.kind, 0), not entry.integrated,
            entry.compute_units, -entry.index)


def check_device_spec(spec):
    """`spec` (a `device=` keyword) as None or a string, checked without OpenCL:
    the public functions call it first, before any work."""
    from .checks import ParameterError

    if isinstance(spec, numbers.Integral) and not isinstance(spec, bool):
        if spec < 0:
            raise ParameterError(f"device index must be 0 or more (see `pixmig devices`), "
                                 f"got {int(spec)}")
        return str(int(spec))  # device=1 means index 1, as "1" does
    if spec is not None and not isinstance(spec, str):
        raise ParameterError(f"device must be an index (int) or a name (str), got {spec!r}")
    if spec is not None and not spec.strip():
        # Not the default device: an empty --device is more likely a script's unset
        # variable than a choice (an empty PIXMIG_DEVICE, though, counts as unset).
        raise ParameterError("device must name a device (an index, gpu or cpu, or part of "
                             "its name: see `pixmig devices`), got an empty string")
    return spec


@keyword_checked
def choose_device(spec: str | None = None) -> DeviceEntry:
    """The device that would be used.

    Parameters
    ----------
    spec : str or int, optional
        A flat index from `list_devices` (``"1"``), pyopencl's
        platform:device form (``"0:1"``), a kind (``"gpu"``, ``"cpu"``) or
        part of the platform or device name, case-insensitive; among several
        matches the best by `_score`: a usable device, then a GPU (a discrete
        one before one that shares host memory), a CPU, an accelerator, then
        the most compute units.

    Returns
    -------
    DeviceEntry

    Raises
    ------
    OpenCLUnavailable
        No OpenCL platform is installed (the message says what to install),
        or nothing matches the spec (the message lists the devices).

    Notes
    -----
    Order of precedence: `spec` (the ``--device`` option), ``PIXMIG_DEVICE``,
    ``PYOPENCL_CTX``, then the best device by kind (GPU first) and size.
    """
    spec = check_device_spec(spec)
    entries = list_devices()
    if not entries:
        raise OpenCLUnavailable(no_device_message())
    for origin, candidate in (("device ", spec),
                              ("PIXMIG_DEVICE=", os.environ.get("PIXMIG_DEVICE"))):
        if candidate and candidate.strip():  # an empty or blank variable counts as unset
            try:
                if _PLATFORM_DEVICE.match(candidate.strip()):
                    return _match_pyopencl_ctx(candidate.strip(), entries, origin=origin)
                return _match(candidate, entries)
            except DeviceNotFound as error:
                if origin == "device " or str(error).startswith(origin):
                    raise
                # The variable may be long forgotten: name it.
                raise DeviceNotFound(f"{origin}{candidate!r} (from the environment): {error}") \
                    from None
    ctx_spec = os.environ.get("PYOPENCL_CTX")
    if ctx_spec:
        try:
            return _match_pyopencl_ctx(ctx_spec, entries)
        except DeviceNotFound as error:
            if str(error).startswith("PYOPENCL_CTX="):
                raise
            raise DeviceNotFound(f"PYOPENCL_CTX={ctx_spec!r} (from the environment): {error}") \
                from None
    return max(entries, key=_score)


_PLATFORM_DEVICE = re.compile(r"^\d+:\d*$")


def _match_pyopencl_ctx(spec: str, entries: list[DeviceEntry],
                        origin: str = "PYOPENCL_CTX=") -> DeviceEntry:
    platform_spec, _, device_spec = spec.partition(":")
    platforms = list(dict.fromkeys(e.platform for e in entries))
    if platform_spec.isdigit() and int(platform_spec) < len(platforms):
        platform = platforms[int(platform_spec)]
    else:
        matching = [p for p in platforms if platform_spec.lower() in p.lower()]
        if not matching:
            raise DeviceNotFound(f"{origin}{spec!r} names no platform; "
                                    f"available: {', '.join(platforms)}")
        platform = matching[0]
    on_platform = [e for e in entries if e.platform == platform]
    if ":" in device_spec:
        raise DeviceNotFound(f"{origin}{spec!r} has too many fields: the form is "
                             "platform:device, e.g. 0:0 (`pixmig devices` lists them)")
    if not device_spec:
        return on_platform[0]
    if device_spec.isdigit():
        if int(device_spec) < len(on_platform):
            return on_platform[int(device_spec)]
        raise DeviceNotFound(
            f"{origin}{spec!r}: platform {platforms.index(platform)} ({platform}) has no device "
            f"{device_spec}, only {len(on_platform)} (0 to {len(on_platform) - 1}); "
            f"`pixmig devices` lists them")
    return _match(device_spec, on_platform)


@contextlib.contextmanager
def _keeping_sigterm_handler():
    """Put the SIGTERM, SIGINT and SIGHUP handlers back after the block.

    PoCL installs its own handlers for these, with SA_RESETHAND, when it
    first lists its devices (or creates its first context): a second SIGTERM
    (``timeout`` sends one to the process and one to its group) then killed the
    process before `pixmig` could remove its temporary file, and a SIGINT or
    SIGHUP that the shell had told the process to ignore (``cmd &`` in a
    script, nohup) broke a kernel build ("1 error generated.") instead of
    being ignored.
    """
    main = threading.current_thread() is threading.main_thread()
    # SIGHUP too: PoCL takes it over alike, and under nohup a hangup then broke the
    # kernel builds of a --jobs batch's workers.
    kept = (signal.SIGTERM, signal.SIGINT) + ((signal.SIGHUP,) if hasattr(signal, "SIGHUP")
                                              else ())
    previous = {sig: signal.getsignal(sig) for sig in kept} if main else {}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            if handler is not None:  # None: not set from Python; nothing to put back
                signal.signal(sig, handler)


#: Whether this process has asked for a kernel: after a stop, work may then
#: still run on a device (see `kernels_used`).
_KERNELS_USED = False


def kernels_used() -> bool:
    """Whether any kernel was made in this process (so work may still run)."""
    return _KERNELS_USED


#: Program builds under way: pyopencl holds its cache's lock file meanwhile.
_BUILDING = 0


def building() -> bool:
    """Whether a program build is under way in this process (`pixmig`'s stop
    then unwinds, so that pyopencl's cache lock is released, rather than
    ending the process at once)."""
    return _BUILDING > 0


#: How often `Runtime.finish` looks at the queue itself, besides its callback.
FINISH_POLL_S = 0.05


class Runtime:
    """One context and queue, with its program and kernel caches."""

    def __init__(self, entry: DeviceEntry):
        cl = _cl()
        _, device = _all_devices()[entry.index]
        self.entry = entry
        self.device = device
        with _keeping_sigterm_handler():
            self.context = cl.Context([device])
        self.queue = cl.CommandQueue(self.context)
        self._programs: dict[tuple[str, str], object] = {}
        self._threads = threading.local()  # each thread's own kernel objects
        self._held: list[tuple] = []  # see hold_until_finished
        self._held_lock = threading.Lock()
        # OpenCL lets float division and sqrt be off by 2.5 and 3 ulp; the
        # roundup ranking, the hash noise and the weights then differ between
        # devices.  Ask for IEEE rounding where the device offers it.
        self.base_options = ("-cl-std=CL1.2",)
        if device.single_fp_config & cl.device_fp_config.CORRECTLY_ROUNDED_DIVIDE_SQRT:
            self.base_options += ("-cl-fp32-correctly-rounded-divide-sqrt",)
        if "portable computing language" in device.platform.name.lower():
            # kernels/builtins.h: clang builtins where PoCL's library calls are slow; other
            # clang-based compilers (ROCm, NEO) keep the standard functions and their rounding.
            self.base_options += ("-DPIXMIG_POCL",)
        self._lock = threading.Lock()
        #: The largest work-group every kernel built so far can take (stages.launch);
        #: a kernel's own limit may be below the device's where it needs many registers.
        self.group_limit = int(device.max_work_group_size)
        #: The largest group side per dimension (CL_DEVICE_MAX_WORK_ITEM_SIZES): a
        #: shape such as (8, 8) may pass group_limit yet be refused (Apple's CPU: 1024 x 1 x 1).
        self.item_limits = tuple(int(n) for n in device.max_work_item_sizes)

    def kernel(self, filename: str, name: str, options: tuple[str, ...] = ()):
        """The cached `cl.Kernel` `name` of ``kernels/<filename>`` built with `options`.

        The program is built once per context; the kernel object is this
        thread's own, because setting a kernel's arguments and enqueueing it
        are two steps that another thread must not come between.
        """
        global _KERNELS_USED
        _KERNELS_USED = True
        opts = " ".join(self.base_options + tuple(options))
        key = (filename, opts, name)
        kernels = self._threads.__dict__.setdefault("kernels", {})
        kernel = kernels.get(key)
        if kernel is None:
            cl = _cl()
            with self._lock:
                program = self._program(filename, opts)
                kernel = kernels[key] = cl.Kernel(program, name)
                info = cl.kernel_work_group_info
                # A kernel built for one group shape (reqd_work_group_size) is launched
                # with that shape only, whatever limit it reports.
                if not any(kernel.get_work_group_info(info.COMPILE_WORK_GROUP_SIZE,
                                                      self.device)):
                    limit = kernel.get_work_group_info(info.WORK_GROUP_SIZE, self.device)
                    self.group_limit = min(self.group_limit, int(limit))
        return kernel

    def _program(self, filename: str, options: str):
        cl = _cl()
        source = kernel_source(filename)
        key = (hashlib.sha256(source.encode()).hexdigest(), options)
        program = self._programs.get(key)
        if program is None:
            global _BUILDING
            _BUILDING += 1
            try:
                program = cl.Program(self.context, source).build(options=options)
            except cl.RuntimeError as error:
                raise KernelBuildError(
                    f"building kernels/{filename} with options {options!r} failed on "
                    f"{self.entry.label}:\n{error}") from error
            finally:
                _BUILDING -= 1
            self._programs[key] = program
        return program

    def max_alloc(self) -> int:
        return int(self.device.max_mem_alloc_size)

    def finish(self) -> None:
        """Wait until the queue's work is done, as ``queue.finish()``, but stoppable.

        A blocking OpenCL call holds the interpreter until it returns, so a
        Ctrl-C or SIGTERM would wait for a whole tile (seconds).  Here the
        device's completion callback sets an event that Python waits on, which
        signals interrupt; its status is looked at every FINISH_POLL_S too, in
        case a driver never calls back.
        """
        cl = _cl()
        with self._held_lock:
            held = len(self._held)  # held before the marker: their work precedes it
        marker = cl.enqueue_marker(self.queue)
        self.queue.flush()
        complete = cl.command_execution_status.COMPLETE
        # COMPLETE is 0; an error is negative, and the next blocking call raises it.
        if marker.command_execution_status > complete:
            done = threading.Event()
            marker.set_callback(complete, lambda status: done.set())
            while not done.wait(FINISH_POLL_S):
                if marker.command_execution_status <= complete:
                    break
        # The work queued before the marker is done: its host memory may go.
        with self._held_lock:
            del self._held[:held]

    def hold_until_finished(self, *objects) -> None:
        """Keep `objects` (host memory the device writes into) alive until `finish`.

        A stop interrupts `finish` while kernels still run; the exception then
        unwinds the frames that own their output arrays, and freeing an
        array a kernel writes into corrupted the heap (a segfault seconds
        later).  Held here, they outlive the kernels: to the next `finish`,
        or to the process's end, which `cli.console_main` makes immediate.
        """
        with self._held_lock:
            self._held.append(objects)


def kernel_source(filename: str) -> str:
    """Source of a kernel file with its ``#include "name"`` lines expanded.

    Files come from inside the installed package, else the checkout's
    `kernels/`; expanding here keeps the build independent of include paths
    and makes the cache key cover the headers too.
    """
    return _INCLUDE.sub(lambda match: kernel_source(match.group(1)), _read_kernel_file(filename))


_INCLUDE = re.compile(r'^#include "([A-Za-z0-9_.]+)"$', re.M)


def _read_kernel_file(filename: str) -> str:
    packaged = resources.files("pixmig_cl") / "kernels" / filename
    if packaged.is_file():
        return packaged.read_text()
    checkout = Path(__file__).resolve().parent.parent / "kernels" / filename
    if checkout.is_file():
        return checkout.read_text()
    raise FileNotFoundError(
        f"kernel source {filename} is missing from the package and the checkout; reinstall pixmig-cl")


_runtimes: dict[DeviceEntry, Runtime] = {}
_runtime_lock = threading.Lock()


def get_runtime(device: str | None = None) -> Runtime:
    """The runtime of ``choose_device(device)``, created on first use and kept.

    The choice is made afresh on every call, so ``PIXMIG_DEVICE`` and
    ``PYOPENCL_CTX`` are honoured after an explicit `device`, and a CPU
    fallback for one file does not move the next ones off the GPU; each
    device keeps its own context and built programs.
    """
    entry = choose_device(device)
    if entry.unusable:
        raise OpenCLUnavailable(f"{entry.label} cannot run pixmig: {entry.unusable}; choose "
                                f"another device with --device (see `pixmig devices`)")
    with _runtime_lock:
        runtime = _runtimes.get(entry)
        if runtime is None:
            runtime = _runtimes[entry] = Runtime(entry)
        return runtime


def _device_failure(error: BaseException) -> bool:
    """Whether `error` is a device build or allocation failure, worth retrying elsewhere."""
    cl = _cl()
    if isinstance(error, (KernelBuildError, cl.MemoryError)):
        return True
    if isinstance(error, cl.Error):
        text = str(error).upper()
        return any(code in text for code in ("OUT_OF_RESOURCES", "OUT_OF_HOST_MEMORY",
                                              "MEM_OBJECT_ALLOCATION_FAILURE",
                                              "BUILD_PROGRAM_FAILURE", "INVALID_BUFFER_SIZE",
                                              "INVALID_WORK_ITEM_SIZE",
                                              # roundup's 16 x 1 and geodesic's 8 x 8 groups
                                              # on a kernel whose registers allow fewer
                                              "INVALID_WORK_GROUP_SIZE"))
    return False


def with_cpu_fallback(work, device: str | None = None, warn=None):
    """``work(device)``; if that runs on a GPU and fails to build or allocate, ``work(cpu)``.

    The retry uses the best CPU device, after a one-line warning through
    `warn` (default: printed to stderr).  Errors on CPU devices, errors that
    are not device failures, and every error while the environment variable
    PIXMIG_NO_CPU_FALLBACK is set (to anything but 0), propagate unchanged.
    """
    try:
        return work(device)
    except Exception as error:  # noqa: BLE001 - filtered just below
        if not _device_failure(error) or os.environ.get("PIXMIG_NO_CPU_FALLBACK", "0") != "0":
            raise  # (the switch: a GPU check must see the GPU's failures)
        entry = choose_device(device)
        cpus = [e for e in list_devices() if e.kind == "CPU"]
        if entry.kind != "GPU" or not cpus:
            raise
        cpu = max(cpus, key=_score)
        first = str(error).splitlines()[0] if str(error) else type(error).__name__
        message = (f"pixmig: warning: {entry.label} failed ({type(error).__name__}: {first}); "
                   f"running on {cpu.label} instead")
        (warn or (lambda text: print(text, file=sys.stderr)))(message)
        return work(str(cpu.index))
