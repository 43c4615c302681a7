"""orchardnav.paths"""
