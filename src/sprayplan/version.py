"""sprayplan's version (one place: the package, the CLI and the files it writes read it)."""

__version__ = "0.1.0"
