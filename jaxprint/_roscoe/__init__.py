"""Internals of jaxprint (see docs/architecture.md)."""
