"""Collision prediction (Sections 2.4, 3.1): the distance d(s, t) and its derivatives,
the alarm function F_a (closed form and LPs), and the alarm classifier LeafSystem.
"""
