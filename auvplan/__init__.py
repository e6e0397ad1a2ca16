"""auvplan: time-optimal trajectories for autonomous underwater vehicles.

The pipeline: :mod:`auvplan.config.loader` (YAML in) -> :mod:`auvplan.model.vehicle` (Fossen's
6-DOF model) -> the methods -> the result -> output files.
"""
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("auvplan")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
