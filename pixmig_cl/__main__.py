"""``python -m pixmig_cl``: the `pixmig` command."""

import sys

from .cli import main

sys.exit(main())
