"""Vehicle calibration from one logged drive (``orchardnav calibrate``, docs/calibration.md)."""
