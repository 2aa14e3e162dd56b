"""The ``grain2biot`` command line.

    grain2biot run [SCENE] [-o OUT] [--set SECTION.KEY=VALUE]... [--resume OUT] [--scheduler ADDRESS]
    grain2biot scenes
    grain2biot check SCENE [--set ...]
    grain2biot report OUT

SCENE is a path to a TOML file or the name of a built-in scene; none runs the default scene.  A user error
(bad scene key, missing file, unstable run) exits non-zero with a one-paragraph message and no traceback;
``--debug`` shows the traceback.
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

EXIT_USER_ERROR = 2
EXIT_UNSTABLE = 3


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    # the common options work before or after the command (`grain2biot -q run` and `grain2biot run -q`)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                        help="more log output (-vv for debug)")
    common.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                        help="warnings and errors only, no progress bars")
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    p = argparse.ArgumentParser(prog="grain2biot", description="Sediment poromechanics from grains to beds.",
                                parents=[common])
    p.add_argument("--version", action="version", version=f"grain2biot {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def command(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, parents=[common])

    r = command("run", "run a scene (default: the built-in default scene)")
    r.add_argument("scene", nargs="?", help="scene file (.toml) or built-in scene name")
    r.add_argument("-o", "--out", type=Path, help="output folder (default runs/<run name>)")
    r.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scene value (repeatable), e.g. --set continuum.nz=40")
    r.add_argument("--resume", type=Path, metavar="OUT", help="continue a killed run from its checkpoint")
    r.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address for ensembles")
    r.add_argument("--no-progress", action="store_true", help="no progress bars")

    command("scenes", "list the built-in scenes")
    c = command("check", "validate a scene without running it")
    c.add_argument("scene", nargs="?")
    c.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    rp = command("report", "rebuild OUT/report from OUT/results.h5")
    rp.add_argument("out", type=Path)
    return p


def _setup_logging(verbose: int, quiet: bool) -> None:
    level = logging.WARNING if quiet else (logging.INFO if verbose <= 1 else logging.DEBUG)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    for noisy in ("numba", "matplotlib", "PIL", "h5py", "distributed", "asyncio", "skfem"):
        logging.getLogger(noisy).setLevel(logging.WARNING)


def _dispatch(args) -> int:
    from . import api
    from .scenes import builtin_scenes, DEFAULT_SCENE

    if args.command == "run":
        if args.resume is not None:
            out = args.out or args.resume
            path = api.run_scene(None, out, resume=True, progress=not (args.no_progress or args.quiet),
                                 scheduler=args.scheduler)
        else:
            path = api.run_scene(args.scene, args.out, args.overrides or None,
                                 progress=not (args.no_progress or args.quiet), scheduler=args.scheduler)
        print(f"results: {path}")
        report = path.parent / "report" / "index.html"
        if report.exists():
            print(f"report:  {report}")
        return 0
    if args.command == "scenes":
        scenes = builtin_scenes()
        width = max(len(n) for n in scenes) if scenes else 10
        for name, desc in scenes.items():
            mark = " (default)" if name == DEFAULT_SCENE else ""
            print(f"{name:<{width}}  {desc}{mark}")
        return 0
    if args.command == "check":
        resolved = api.check_scene(args.scene, args.overrides or None)
        sections = ", ".join(f"[{s}]" for s in resolved if s != "run")
        print(f"ok: job {resolved['run']['job']!r}, sections {sections or '(none)'}")
        return 0
    if args.command == "report":
        from .report import build_report

        print(f"report: {build_report(args.out)}")
        return 0
    _parser().print_help()
    return EXIT_USER_ERROR


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    for name, default in (("verbose", 0), ("quiet", False), ("debug", False)):
        if not hasattr(args, name):
            setattr(args, name, default)
    _setup_logging(args.verbose if not args.quiet else 0, args.quiet)
    if args.command == "run" and args.verbose == 0 and not args.quiet:
        logging.getLogger().setLevel(logging.INFO)
    try:
        return _dispatch(args)
    except KeyboardInterrupt:
        print("grain2biot: interrupted (the last checkpoint is kept; continue with `run --resume OUT`)",
              file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - turn every failure into a message, traceback only with --debug
        if args.debug:
            raise
        unstable = type(exc).__name__ in ("InstabilityError", "SolverError", "NonFiniteError")
        user = isinstance(exc, (ValueError, FileNotFoundError, OSError, KeyError)) or unstable
        kind = "unstable run" if unstable else ("error" if user else f"internal error ({type(exc).__name__})")
        print(f"grain2biot: {kind}: {exc}", file=sys.stderr)
        if unstable:
            print("grain2biot: the last good checkpoint is kept in the output folder", file=sys.stderr)
        if not user:
            print("grain2biot: run again with --debug for the traceback, and please report it", file=sys.stderr)
        return EXIT_UNSTABLE if unstable else (EXIT_USER_ERROR if user else 1)


if __name__ == "__main__":
    raise SystemExit(main())
