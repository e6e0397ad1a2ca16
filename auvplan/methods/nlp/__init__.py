"""Method 1: the discretised time-optimal NLP (Heun's scheme, Pyomo, Ipopt)."""
from auvplan.methods.nlp.method import solve_nlp

__all__ = ["solve_nlp"]
