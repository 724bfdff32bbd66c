"""The ``dropswell`` command line.

Each command lives in ``dropswell/commands/<name>.py`` and defines ``HELP``,
``add_arguments(parser)`` and ``execute(args) -> dict | None`` (optionally
``render(result) -> str`` for text output and ``TAKES_CASE = True`` for the
optional CASE argument with ``--set``). This module only wires them up and
turns errors into exit statuses. Warnings about the case
(:func:`hierarchy.case.case_warnings`) go to stderr as ``dropswell CMD:
warning: ...`` lines. A command may append callables to ``args.deferred``:
optional files (figures, overlays) written *after* the result is printed, so
a figure that cannot be written never loses a computed result. Exit statuses:

* 0 success;
* 2 bad input: one line on stderr naming the field, the value and what was
  expected, no traceback (an output path that cannot be written is bad input
  too);
* 3 solver failure: what failed and at what time (the runner has already kept
  the last good state); a command whose whole work failed after it printed its
  result (``args.failure``, e.g. a sweep whose every point failed) exits 3 too.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

COMMANDS = (
    "equilibrium",
    "fit-chi",
    "classify",
    "presets",
    "run",
    "regime-map",
    "sweep",
    "report",
    "fit-diffusivity",
    "profile",
    "compare",
    "calibrate",
)


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line with exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _command_module(name: str):
    module_name = "dropswell.commands." + name.replace("-", "_")
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name == module_name:
            return None
        raise


def _add_case_arguments(parser) -> None:
    parser.add_argument(
        "case", nargs="?", default=None, metavar="CASE",
        help="case preset name or TOML file (default: seed-disc, which carries the published material)",
    )
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
        help='override a case field after loading, e.g. --set "sample.thickness=2 mm" (repeatable)',
    )


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole command line; with ``only`` (a command name) the other commands
    are listed by name and help but their arguments are not built (their
    ``add_arguments`` may import what that command needs: the start-up of one
    command does not pay for the others, benchmarks/NOTES.md "Start-up of one run")."""
    from . import __version__

    parser = _Parser(
        prog="dropswell",
        description=(
            "Droplet-train induced swelling of elastomers: regimes, shapes, sizes and rates "
            "from a model hierarchy (closed forms, 1-D and 2-D finite volumes, axisymmetric FE)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"dropswell {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        module = _command_module(name)
        if module is None:
            continue
        # argparse %-formats help strings (not descriptions): escape a literal "95 %"
        command = sub.add_parser(name, help=module.HELP.replace("%", "%%"),
                                 description=getattr(module, "DESCRIPTION", module.HELP))
        if only is not None and name != only:
            continue
        if getattr(module, "TAKES_CASE", False):
            _add_case_arguments(command)
        module.add_arguments(command)
        if getattr(module, "PRINTS_RESULT", True):
            command.add_argument("--json", action="store_true", help="print one JSON object on stdout, nothing else")
        command.set_defaults(_module=module)
    return parser


def command_named(argv) -> str | None:
    """The command ``argv`` runs (the first word that is not an option: the
    top-level options take no value), None when it names none of ours."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in COMMANDS else None
    return None


def render_text(result: dict, indent: str = "") -> str:
    lines = []
    for key, value in result.items():
        if isinstance(value, dict):
            lines.append(f"{indent}{key}:")
            lines.append(render_text(value, indent + "  "))
        elif isinstance(value, float):
            lines.append(f"{indent}{key}: {value:.6g}")
        else:
            lines.append(f"{indent}{key}: {value}")
    return "\n".join(lines)


def _warn(command: str, messages) -> None:
    for message in messages:
        print(f"dropswell {command}: warning: {message}", file=sys.stderr)


def _show_own_warnings(command: str) -> None:
    """Python warnings of this program's categories (e.g. :class:`hierarchy.disk_cache.CacheWarning`)
    as ``dropswell CMD: warning: ...`` lines; the others as Python shows them. A cache directory that
    cannot be used is then switched off for this process's children too (sweep and map workers),
    so the warning is printed once."""
    import os
    import warnings

    from hierarchy.disk_cache import CACHE_ENV, BuildNotice, CacheWarning

    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if category.__module__.partition(".")[0] not in ("hierarchy", "reduced", "fullfe", "dropswell"):
            return shown(message, category, filename, lineno, file, line)
        if issubclass(category, BuildNotice):
            print(f"dropswell {command}: note: {message}", file=sys.stderr, flush=True)
            return None
        if issubclass(category, CacheWarning):
            os.environ[CACHE_ENV] = ""
        _warn(command, [str(message)])

    warnings.showwarning = show


def _matplotlib_directory() -> None:
    """matplotlib keeps its font cache in ``$MPLCONFIGDIR``, else ``~/.config/matplotlib`` and
    ``~/.cache/matplotlib``; where those cannot be written (a read-only home) it makes a temporary
    directory in every process, with two lines on stderr, and rebuilds the font cache each time.
    Then ``MPLCONFIGDIR`` is set to ``matplotlib`` in this program's cache, or to a private directory
    under the system's temporary one, kept between runs."""
    import os
    import tempfile
    from pathlib import Path

    from hierarchy import disk_cache

    if os.environ.get("MPLCONFIGDIR"):
        return
    home = os.path.expanduser("~")
    config = Path(os.environ.get("XDG_CONFIG_HOME") or os.path.join(home, ".config")) / "matplotlib"
    cache = Path(os.environ.get("XDG_CACHE_HOME") or os.path.join(home, ".cache")) / "matplotlib"
    if not (disk_cache.unwritable(config) or disk_cache.unwritable(cache)):
        return
    root = disk_cache.root()
    folder = root / "matplotlib" if root is not None else None
    if folder is None or disk_cache.unwritable(folder):
        folder = disk_cache.private_directory(Path(tempfile.gettempdir()), "dropswell-matplotlib-")
    if folder is not None:
        os.environ["MPLCONFIGDIR"] = str(folder)  # read when matplotlib is imported, here and in children


def main(argv=None) -> int:
    """Run one command; its exit status (the table in this module's docstring)."""
    import warnings

    from .run import interrupts

    shown = warnings.showwarning
    interrupts.install()
    try:
        return _main(argv)
    finally:
        warnings.showwarning = shown  # (main is called in-process by tests and scripts)
        interrupts.uninstall()


def _main(argv) -> int:
    from .run import interrupts

    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        return _command(argv)
    except KeyboardInterrupt as error:  # a signal before the command started, or after it printed
        print(f"dropswell {command_named(argv) or ''}: interrupted ({interrupts.requested() or 'SIGINT'})".replace(
            " :", ":"), file=sys.stderr)
        return interrupts.exit_status(error)


def _command(argv) -> int:
    from hierarchy.errors import InputError, SolverError

    from .run import interrupts
    from .run.safe_io import OutputPathError, json_safe

    parser = build_parser(only=command_named(argv))
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    module = args._module
    args.deferred = []
    args.warn = lambda messages: _warn(args.command, messages)
    _show_own_warnings(args.command)
    _matplotlib_directory()
    try:
        if getattr(module, "TAKES_CASE", False):
            from hierarchy.case import case_warnings, read_case
            from hierarchy.presets import DEFAULT_CASE

            args.case_source = args.case or DEFAULT_CASE
            args.case = read_case(args.case_source, args.overrides)
            args.warn(case_warnings(args.case))
        result = module.execute(args)
    except InputError as error:
        print(f"dropswell {args.command}: error: {error}", file=sys.stderr)
        return 2
    except OutputPathError as error:
        print(f"dropswell {args.command}: error: output {error}", file=sys.stderr)
        return 2
    except SolverError as error:
        where = f" (last converged time {error.time_reached:.6g} s)" if error.time_reached is not None else ""
        print(f"dropswell {args.command}: solver failure: {error}{where}", file=sys.stderr)
        return 3
    except KeyboardInterrupt as error:
        print(f"dropswell {args.command}: interrupted ({interrupts.requested() or 'SIGINT'})", file=sys.stderr)
        return interrupts.exit_status(error)
    if result is not None:
        result = json_safe(result)
        text = json.dumps(result) if getattr(args, "json", False) else getattr(module, "render", render_text)(result)
        try:
            print(text, flush=True)
        except BrokenPipeError:  # e.g. piped into head: not an error of ours
            sys.stderr.close()
    try:
        for write in args.deferred:  # optional files, after the result is safe on stdout
            write()
    except OutputPathError as error:
        print(f"dropswell {args.command}: error: output {error} (the result above was computed)", file=sys.stderr)
        return 2
    if getattr(args, "failure", None):  # a result that reports a failure of all its work (e.g. every sweep point)
        print(f"dropswell {args.command}: solver failure: {args.failure}", file=sys.stderr)
        return 3
    return 0


def entry() -> None:
    """The console script ``dropswell`` (and ``python -m dropswell``):
    :func:`main`, then exit. After a command that declares ``FAST_EXIT = True``
    (its files are written and closed when it returns: ``run``) the process
    ends at once, without the interpreter's teardown of the loaded libraries
    (numba's LLVM, matplotlib: 0.26-0.42 s of a 2-3 s ``dropswell run``;
    benchmarks/NOTES.md), unless a profiler or tracer is active (``python -m
    cProfile``, coverage, a debugger: they report at the interpreter's exit).
    Every other command, and an exception, exits the ordinary way, with SIGINT
    and SIGTERM ignored during that teardown (the command's work is done; its
    status is the one returned)."""
    import os
    import signal

    from .run import interrupts

    interrupts.install()  # first: SIGTERM as SIGINT from here on, both reported in one line
    status = main()

    def flush() -> None:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # a closed pipe (e.g. `| head`): nothing left to lose
                pass

    # the command's work is complete: a signal now must not end the teardown half-way with a signal's
    # status (Python restores the default actions while it finalises)
    for number in (signal.SIGINT, getattr(signal, "SIGTERM", None)):
        if number is not None:
            signal.signal(number, signal.SIG_IGN)
    name = command_named(sys.argv[1:])
    module = _command_module(name) if name else None
    # stopped by a signal: its files are complete or absent, and a pool or cluster stopped half-way
    # has nothing to tear down that could be waited for
    observed = sys.getprofile() is not None or sys.gettrace() is not None
    if not observed and (getattr(module, "FAST_EXIT", False) or status in interrupts.EXIT_STATUS.values()):
        flush()
        os._exit(status)
    raise SystemExit(status)


if __name__ == "__main__":  # pragma: no cover
    entry()
