"""The package version (one home, read by setuptools without importing the package)."""

__version__ = "0.1.0"
