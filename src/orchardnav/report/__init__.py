"""orchardnav.report"""
