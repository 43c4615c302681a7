"""``python -m orchardnav`` = the ``orchardnav`` command."""

from orchardnav.cli import main

main()
