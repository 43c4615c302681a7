"""orchardnav.control"""
