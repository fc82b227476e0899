"""Internals of :mod:`jaxprint.pipe` (re-exported there)."""
