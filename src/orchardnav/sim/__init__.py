"""orchardnav.sim"""
