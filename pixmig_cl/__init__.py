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


def _exit_while_loading(signum, frame):
    """Ctrl-C, SIGTERM or SIGHUP while the command loads: nothing is written yet, so it
    ends at once with its one line (raising could be swallowed or re-wrapped
    by an import under way, and the command then went on or printed a traceback)."""
    words = {_signal.SIGINT: b"interrupted", _signal.SIGTERM: b"terminated"}.get(signum,
                                                                                b"hung up")
    _os.write(2, b"pixmig: " + words + b"\n")
    _os._exit(130 if signum == _signal.SIGINT else 128 + signum)


# In the command only (a library leaves signals alone), until `cli.main`
# puts its own handlers in their place; a signal ignored at the start
# (``nohup``, ``cmd &`` in a script) stays ignored.
if _is_the_command():
    import signal as _signal

    for _sig, _default in ((_signal.SIGINT, _signal.default_int_handler),
                           (_signal.SIGTERM, _signal.SIG_DFL),
                           (getattr(_signal, "SIGHUP", None), _signal.SIG_DFL)):
        if _sig is None:  # Windows: no SIGHUP
            continue
        if _signal.getsignal(_sig) is _default:
            _signal.signal(_sig, _exit_while_loading)

from .runtime import choose_device, list_devices
from .upsample import METHODS, PRESETS, MigrateParams, migrate_lattice, upsample
from .noise import estimate_noise
from .filtering import roundup
from .geodesic_filter import geodesic
from .enrichment import enrich
from .painterly import watercolor
from .warping import WarpParams, segment, warp

__version__ = "0.1.0"
__all__ = ["upsample", "migrate_lattice", "MigrateParams", "PRESETS", "METHODS", "estimate_noise",
           "warp", "segment", "WarpParams", "watercolor", "roundup", "geodesic", "enrich",
           "list_devices", "choose_device", "__version__"]
