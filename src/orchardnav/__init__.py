"""orchardnav: GNSS-RTK guided trajectory tracking for tracked orchard vehicles.

Import light: subpackages are imported on use so that ``orchardnav --help``
stays instant.
"""

import time as _time

__version__ = "0.1.0"

#: ``time.monotonic()`` at the package's import [s]: ``elapsed.since_start``'s origin where
#: the process's start time cannot be read
_IMPORTED = _time.monotonic()

#: the key of the version in every JSON output of ``run`` and ``benchmark``
VERSION_KEY = "orchardnav_version"
