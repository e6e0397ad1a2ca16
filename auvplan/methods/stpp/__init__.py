"""Method 2: STPP_p, the switching-time parameterisation (DOP853 shooting, cyipopt)."""
from auvplan.methods.stpp.method import solve_stpp

__all__ = ["solve_stpp"]
