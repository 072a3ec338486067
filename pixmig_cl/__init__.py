"""pixmig-cl: edge-preserving upsampling by pixel migration, on OpenCL."""

from .runtime import choose_device, list_devices
from .upsample import METHODS, PRESETS, MigrateParams, migrate_lattice, upsample
from .filtering import roundup
from .geodesic_filter import geodesic
from .enrichment import enrich
from .painterly import watercolor
from .warping import WarpParams, segment, warp

__version__ = "0.1.0"
__all__ = ["upsample", "migrate_lattice", "MigrateParams", "PRESETS", "METHODS",
           "warp", "segment", "WarpParams", "watercolor", "roundup", "geodesic", "enrich",
           "list_devices", "choose_device", "__version__"]

