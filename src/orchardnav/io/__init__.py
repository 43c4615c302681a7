"""orchardnav.io"""
