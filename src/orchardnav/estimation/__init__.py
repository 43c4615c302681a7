"""orchardnav.estimation"""
