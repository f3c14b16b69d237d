"""hctsweep: particle-method (MPS) simulation of red blood cells in 2D channel flow.

Reproduces and extends Tsubota, Wada & Yamaguchi, "Simulation Study on Effects of
Hematocrit on Blood Flow Properties Using Particle Method", J. Biomech. Sci. Eng. 1 (2006).
"""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("hctsweep")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
