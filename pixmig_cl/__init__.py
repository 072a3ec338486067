"""pixmig-cl: edge-preserving upsampling by pixel migration, on OpenCL."""

import os as _os
import sys as _sys


def _is_the_command() -> bool:
    """True in the `pixmig` script and in ``python -m pixmig_cl``, not where a
    program of the user's imports the package."""
    if _os.path.basename(_sys.argv[0] if _sys.argv else "") in ("pixmig", "pixmig.exe"):
        return True
    given = getattr(_sys, "orig_argv", [])
    return any(flag == "-m" and module == "pixmig_cl" for flag, module in zip(given, given[1:]))


class _Terminated(BaseException):
    """SIGTERM (``kill``, ``timeout``) in the `pixmig` command, raised so that its
    temporary files are removed (`pixmig_cl.cli.Terminated`)."""


def _terminated(signum, frame):
    raise _Terminated


# Ctrl-C or SIGTERM while numpy and the rest load, before the command's own
# handlers exist: its one line and exit code, as later, not a traceback or a
# death by the signal.  Only in the command: a library leaves signals alone.
_loading_the_command = _is_the_command()
if _loading_the_command:
    import signal as _signal

    if _signal.getsignal(_signal.SIGTERM) is _signal.SIG_DFL:
        _signal.signal(_signal.SIGTERM, _terminated)  # until `cli.main` sets its own
try:
    from .runtime import choose_device, list_devices
    from .upsample import METHODS, PRESETS, MigrateParams, migrate_lattice, upsample
    from .filtering import roundup
    from .geodesic_filter import geodesic
    from .enrichment import enrich
    from .painterly import watercolor
    from .warping import WarpParams, segment, warp
except (KeyboardInterrupt, _Terminated) as stop:
    if not _loading_the_command:
        raise
    interrupted = isinstance(stop, KeyboardInterrupt)
    _sys.stderr.write("pixmig: interrupted\n" if interrupted else "pixmig: terminated\n")
    raise SystemExit(130 if interrupted else 143) from None

__version__ = "0.1.0"
__all__ = ["upsample", "migrate_lattice", "MigrateParams", "PRESETS", "METHODS",
           "warp", "segment", "WarpParams", "watercolor", "roundup", "geodesic", "enrich",
           "list_devices", "choose_device", "__version__"]
