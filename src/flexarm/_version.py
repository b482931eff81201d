"""The package version (one place: ``flexarm.__version__`` and ``flexarm --version`` read it)."""

__version__ = "0.1.0"
