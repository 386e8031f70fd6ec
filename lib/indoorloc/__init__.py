"""indoorloc: indoor localization of a mobile robot by sensor fusion.

A tested library behind the book that reproduces and extends J. Zhou, *Indoor
Localization of a Mobile Robot Using Sensor Fusion*, Massey University, 2011.

Sub-packages follow the parts of the thesis:

``geometry``, ``robot``
    Poses, angle wrapping, frames; the differential-drive parameters (one place).
``sensors``
    Encoders, gyroscope, Northstar, sonar (thesis Sec. 2.1.2, 4.3, 4.7).
``estimators``
    Odometry (Eq. 1-8) and speed from encoder pulses (Eq. 12-18).
``calibration``, ``fusion``, ``navigation``, ``simulation``, ``logs``, ``experiments``
    The remaining chapters; ``experiments`` holds what the book and the CLI run.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("indoorloc")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
