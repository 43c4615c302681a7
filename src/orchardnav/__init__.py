"""orchardnav: GNSS-RTK guided trajectory tracking for tracked orchard vehicles.

Import light: subpackages are imported on use so that ``orchardnav --help``
stays instant.
"""

__version__ = "0.1.0"

#: the key of the version in every JSON output of ``run`` and ``benchmark``
VERSION_KEY = "orchardnav_version"
