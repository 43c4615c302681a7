"""orchardnav.vehicle"""
