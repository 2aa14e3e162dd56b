"""grain2biot workflows: scenes, the CLI, the results store, reports, jobs and ensembles.

The other three packages (``grainscale``, ``continuum``, ``upscaling``) are physics libraries; this one composes
them into runs described by scene files.  See ``docs/DEVELOPING.md`` for the contracts between the pieces and
``docs/API.md`` for the public names (``__all__``): ``run_scene("terzaghi", "out/t")`` runs a scene and returns
its ``results.h5``; ``build_report(out)`` rebuilds its report.
"""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("grain2biot")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.1.0+src"

# public name -> the module that defines it; imported on first use (PEP 562), so ``import workflows`` stays cheap
_EXPORTS = {
    "run_scene": "api", "check_scene": "api", "resolve": "api",
    "ResultsStore": "results", "NonFiniteError": "results", "build_report": "report",
    "builtin_scenes": "scenes", "load_scene": "scenes", "SceneError": "schema", "job_names": "registry",
    "run_ensemble": "ensemble", "settlement_error": "crosscheck", "pressure_error": "crosscheck",
    "CrossCheck": "crosscheck",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from importlib import import_module

    value = getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
