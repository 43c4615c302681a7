"""orchardnav.sensors"""
