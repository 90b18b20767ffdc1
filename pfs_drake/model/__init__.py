"""The model of Section 2: convex polygons, the path r(s) and its terrain, the
robot, the true obstacle motion, and the path dynamics (21).
"""
