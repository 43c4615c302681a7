"""The method registry moved to :mod:`orchardnav.navigation.methods` (the simulator and the
vehicle use the same one); this name stays for scripts that import it from here."""

from orchardnav.navigation.methods import *  # noqa: F403
from orchardnav.navigation.methods import __all__  # noqa: F401
