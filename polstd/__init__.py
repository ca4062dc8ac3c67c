"""polstd: polarimetric standard stars for the Roman Coronagraph Instrument.

Conventions used throughout the package (see README):

* polarization degrees at every public interface are in **percent**; the
  Monte Carlo and model internals work in fractions and say so;
* angles are in degrees; position angles are measured east of north and
  reported in [0, 180);
* the instrument-frame position angle is ``theta' = theta - phi`` with
  ``phi`` the telescope roll angle.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("polstd")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
