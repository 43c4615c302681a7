"""orchardnav.evaluation"""
