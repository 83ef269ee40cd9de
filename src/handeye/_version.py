"""The package version, in a bottom module (``handeye`` and ``handeye.result`` import it)."""

__version__ = "0.1.0"
