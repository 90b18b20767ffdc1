"""The off-line stage (Sections 1, 2.2, 2.5): the skid bound (16), the feasible velocity
band (34)-(38) and the time-optimal nominal plan.
"""
