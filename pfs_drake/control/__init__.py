"""Control (Sections 3.2-3.6, Appendix A): the PFS laws and controller, the band
saturation (80), wheel force allocation (81)-(82) and wheel kinematics.
"""
