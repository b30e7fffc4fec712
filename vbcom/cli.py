"""Command-line plumbing shared by train.py and play.py: one clear line per bad input, checks of output paths.

Light on purpose (standard library only): it runs before torch is imported, so a bad argument fails in
well under a second. A bad input ends the program with `<prog>: error: <one line>` on stderr and exit
status 2 (argparse's); a traceback is printed only with `--debug` or the environment variable
VBCOM_DEBUG=1. An unexpected exception (a bug, not a bad input) is also one line, exit status 1, with a
hint to rerun with --debug.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Callable

DEBUG_ENV = "VBCOM_DEBUG"
BAD_INPUT_EXIT = 2  # as argparse


def debug_requested(argv: list[str]) -> bool:
    return "--debug" in argv or os.environ.get(DEBUG_ENV, "").strip() not in ("", "0")


def _one_line(err: BaseException) -> str:
    text = str(err).strip() or type(err).__name__
    if isinstance(err, KeyError) and text.startswith("'") and text.endswith("'"):
        text = text[1:-1]
    return " ".join(text.split())  # multi-line messages (YAML, MuJoCo) folded onto one line


def run_cli(prog: str, main: Callable[[list[str]], object], argv: list[str]) -> None:
    """Run `main(argv)` and turn any exception into one line and a non-zero exit (unless debugging)."""
    debug = debug_requested(argv)
    try:
        main(argv)
    except SystemExit:
        raise
    except KeyboardInterrupt:
        sys.exit(130)
    except (ValueError, OSError, KeyError, RuntimeError) as err:  # bad input: ConfigError, missing files, ...
        if debug:
            raise
        print(f"{prog}: error: {_one_line(err)}", file=sys.stderr)
        sys.exit(BAD_INPUT_EXIT)
    except Exception as err:  # a bug: still one line, with the way to see more
        if debug:
            raise
        print(f"{prog}: internal error: {type(err).__name__}: {_one_line(err)} (rerun with --debug or "
              f"{DEBUG_ENV}=1 for the traceback)", file=sys.stderr)
        sys.exit(1)


def check_creatable_dir(path: str | Path, option: str) -> Path:
    """Raise ValueError unless `path` is, or can be created as, a writable directory (nothing is created)."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise ValueError(f"{option} {path}: exists and is not a directory")
        if not os.access(path, os.W_OK):
            raise ValueError(f"{option} {path}: directory is not writable")
        return path
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"{option} {path}: cannot be created, {parent} is a file")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {path}: cannot be created, {parent} is not writable")
    return path


def check_creatable_file(path: str | Path, option: str) -> Path:
    """Raise ValueError unless a file can be written at `path` (its folder exists or can be created)."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a directory, give a file name")
    check_creatable_dir(path.absolute().parent, option)
    return path


def check_readable_file(path: str | Path, option: str) -> Path:
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{option} {path}: " + ("is a directory" if path.is_dir() else "file not found"))
    return path


class ArgumentParser(argparse.ArgumentParser):
    """argparse with the usage left out of errors: one line `<prog>: error: ... (see --help)`, exit status 2."""

    def error(self, message: str):
        self.exit(BAD_INPUT_EXIT, f"{self.prog}: error: {message} (see --help)\n")
