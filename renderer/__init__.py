"""Tessera's renderer: the USD scene layer (delegate), settings, color, output and CLI
over the C++ path-tracing core `renderer._core`."""

__version__ = "0.1.0"
