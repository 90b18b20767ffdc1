"""Numerical verification of the paper's Lyapunov claims (`pfs-drake verify`)."""
