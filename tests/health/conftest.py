"""Fixtures of the recording-health tests: see health_support.py."""

from health_support import clean, faulty, jumped

__all__ = ["clean", "faulty", "jumped"]
