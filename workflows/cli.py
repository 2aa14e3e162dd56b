"""The ``grain2biot`` command line.

    grain2biot run [SCENE] [-o OUT] [--set SECTION.KEY=VALUE]... [--resume OUT [--force]] [--scheduler ADDRESS]
    grain2biot scenes
    grain2biot check SCENE [--set ...]
    grain2biot report OUT

SCENE is a path to a TOML file or the name of a built-in scene; none runs the default scene.  ``check`` makes
every check ``run`` makes before its first physics step (schema, files, grain-size distribution, materials), and
a scene that fails them leaves no output folder behind.  Exit status: 0 success, 2 user error (bad scene key or
value, missing or unreadable file, bad output folder, ``--resume`` of a completed run without ``--force``), 3
unstable run, 1 internal error, 130 interrupted (Ctrl-C), 141 (128 + SIGPIPE) when the reader of stdout went away
(``grain2biot scenes | head -1``: quiet, as ``cat`` would be).  A user error prints a one-paragraph message and no
traceback; ``--debug`` prints the traceback as well and keeps the same exit status.
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
import traceback
from pathlib import Path

EXIT_USER_ERROR = 2
EXIT_UNSTABLE = 3
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE: what a shell reports for a writer whose reader closed the pipe


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    # the common options work before or after the command (`grain2biot -q run` and `grain2biot run -q`)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                        help="more log output (-vv for debug)")
    common.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                        help="warnings and errors only, no progress bars")
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="also print the traceback of an error (the exit status stays the same)")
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
                   help="override a scene value (repeatable), e.g. --set run.seed=3 or, for the "
                        "terzaghi scene, --set continuum.ny=80")
    r.add_argument("--resume", type=Path, metavar="OUT", help="continue a killed run from its checkpoint "
                   "(a completed run is refused unless --force)")
    r.add_argument("--force", action="store_true", help="with --resume: run a completed run again from its start, "
                   "overwriting its results")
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
        if args.force and args.resume is None:
            from .schema import SceneError

            raise SceneError("--force", True, "--resume OUT with it", message="--force only goes with --resume OUT "
                             "(a new run into an existing folder needs no flag)")
        if args.resume is not None:
            out = args.out or args.resume
            path = api.run_scene(None, out, resume=True, progress=not (args.no_progress or args.quiet),
                                 scheduler=args.scheduler, force=args.force)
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


def _checkpoint_note(exc: BaseException) -> str:
    """Where the run's checkpoint is, when it left one (api.run_scene tags the exception with its folder)."""
    out = getattr(exc, "grain2biot_out", None)
    if out is not None and (Path(out) / "checkpoint.h5").exists():
        return f"the last checkpoint is kept in {out}; continue with `grain2biot run --resume {out}`"
    return ""


def _quiet_broken_pipe() -> int:
    """stdout's reader went away: point stdout at devnull so that the interpreter's final flush stays silent
    (the recipe of the Python docs, 'Note on SIGPIPE'), and exit as a writer killed by SIGPIPE would."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return EXIT_BROKEN_PIPE


def _report_error(exc: Exception, debug: bool) -> int:
    """One paragraph on stderr for a failure (the traceback first with --debug); returns the exit status."""
    from .registry import JobImportError

    if debug:
        traceback.print_exception(exc)
    unstable = type(exc).__name__ in ("InstabilityError", "SolverError", "NonFiniteError")
    user = isinstance(exc, (ValueError, FileNotFoundError, OSError, KeyError)) or unstable
    if isinstance(exc, JobImportError):  # an installation problem, named with its module and cause
        print(f"grain2biot: error: {exc}", file=sys.stderr)
        return 1
    kind = "unstable run" if unstable else ("error" if user else f"internal error ({type(exc).__name__})")
    print(f"grain2biot: {kind}: {exc}", file=sys.stderr)
    note = _checkpoint_note(exc)
    if unstable and note:
        print(f"grain2biot: {note}", file=sys.stderr)
    if not user and not debug:
        print("grain2biot: run again with --debug for the traceback, and please report it", file=sys.stderr)
    return EXIT_UNSTABLE if unstable else (EXIT_USER_ERROR if user else 1)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    for name, default in (("verbose", 0), ("quiet", False), ("debug", False)):
        if not hasattr(args, name):
            setattr(args, name, default)
    _setup_logging(args.verbose if not args.quiet else 0, args.quiet)
    if args.command == "run" and args.verbose == 0 and not args.quiet:
        logging.getLogger().setLevel(logging.INFO)
    try:
        code = _dispatch(args)
        sys.stdout.flush()  # a closed pipe shows here, not at the interpreter's exit
        return code
    except BrokenPipeError:
        return _quiet_broken_pipe()
    except KeyboardInterrupt as exc:
        if args.debug:
            traceback.print_exception(exc)
        note = _checkpoint_note(exc)
        if args.command == "run":
            note = note or "no checkpoint was written"
        print("grain2biot: interrupted" + (f" ({note})" if note else ""), file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # noqa: BLE001 - turn every failure into a message and an exit status
        return _report_error(exc, args.debug)


if __name__ == "__main__":
    raise SystemExit(main())
