"""Wiring and tools: embedded graph, bag I/O, metrics, figures and the ``halfcar`` CLI."""
