"""tofnav: Time-of-Flight camera recordings to calibration, obstacles, holes, costmaps and plans."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("tofnav")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.1.0"
