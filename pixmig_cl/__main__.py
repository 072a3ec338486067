"""``python -m pixmig_cl``: the `pixmig` command."""

from .cli import console_main

console_main()
