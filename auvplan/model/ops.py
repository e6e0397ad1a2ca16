"""The elementary functions of the one physics, per argument type (floats, numpy,
Pyomo, CasADi): :func:`math_for` picks them, and the model's code (the vehicle, the
gridded fields) is written once on them.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

MATH = SimpleNamespace(sin=math.sin, cos=math.cos, tan=math.tan, abs=abs, name="math")
NUMPY = SimpleNamespace(sin=np.sin, cos=np.cos, tan=np.tan, abs=np.abs, name="numpy")


def _pyomo_ops():
    import pyomo.core as pe

    return SimpleNamespace(sin=pe.sin, cos=pe.cos, tan=pe.tan, abs=abs, name="pyomo")


def _casadi_ops():
    import casadi

    return SimpleNamespace(sin=casadi.sin, cos=casadi.cos, tan=casadi.tan,
                           abs=casadi.fabs, name="casadi")


def math_for(*values):
    """Elementary functions that fit the type of ``values``.

    Parameters
    ----------
    *values : float, ndarray, Pyomo expression or CasADi SX/MX
        Scalars or sequences of scalars.

    Returns
    -------
    types.SimpleNamespace
        With ``sin``, ``cos``, ``tan`` and ``abs``: :mod:`math` for Python floats,
        numpy ufuncs for arrays, Pyomo's intrinsic functions for Pyomo components and
        expressions, CasADi's for CasADi symbols.
    """
    kind = MATH
    for seq in values:
        for v in (seq if isinstance(seq, (list, tuple, np.ndarray)) else (seq,)):
            mod = type(v).__module__
            if mod.startswith("pyomo"):
                return _pyomo_ops()
            if mod.startswith("casadi"):
                return _casadi_ops()
            if isinstance(v, np.ndarray):
                kind = NUMPY
    return kind
