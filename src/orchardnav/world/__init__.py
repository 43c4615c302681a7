"""orchardnav.world"""
