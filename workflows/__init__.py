"""grain2biot workflows: scenes, the CLI, the results store, reports, jobs and ensembles.

The other three packages (``grainscale``, ``continuum``, ``upscaling``) are physics libraries; this one composes
them into runs described by scene files.  See ``docs/DEVELOPING.md`` for the contracts between the pieces.
"""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("grain2biot")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.1.0+src"

__all__ = ["__version__"]
