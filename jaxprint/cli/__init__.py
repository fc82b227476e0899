"""The ``jaxprint`` command line: one module per command (pipe, fit, roscoe, afm, assess, simulate, bench, demo)
and :mod:`jaxprint.cli.common` for what they share. The entry point is :func:`main`."""

from .main import build_parser, main

__all__ = ["main", "build_parser"]
