"""Errors raised by the grain-scale models.

``InstabilityError`` is raised when a simulation goes unstable (non-finite values, an overlap that exceeds a
sane fraction of a radius, a grain that left its domain).  Its message is a diagnosis: which grain, the maximum
overlap ratio, the time step against the critical one, and what to change.
"""
from __future__ import annotations


class InstabilityError(RuntimeError):
    """A DEM run went unstable.  ``diagnosis`` holds the facts as a dict (grain, overlap_ratio, dt, dt_crit...)."""

    def __init__(self, message: str, **diagnosis):
        self.diagnosis = dict(diagnosis)
        if diagnosis:
            facts = ", ".join(f"{k}={_fmt(v)}" for k, v in diagnosis.items())
            message = f"{message} [{facts}]"
        super().__init__(message)


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
