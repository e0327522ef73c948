"""Error types the command line turns into one clear message and an exit code."""

from __future__ import annotations

# Exit codes of the `livedance` command (also listed in README.md).
EXIT_OK = 0
EXIT_FAILURE = 1  # something went wrong while running
EXIT_USAGE = 2  # bad command line (argparse uses 2 as well)
EXIT_BAD_INPUT = 3  # an input file is unreadable, corrupt or holds invalid values
EXIT_CONFIG = 4  # a config file or override is invalid


class LivedanceError(Exception):
    """Base class: a message meant for the user, with the exit code it maps to."""

    exit_code = EXIT_FAILURE


class InputError(LivedanceError, ValueError):
    """A file or array given to livedance is malformed; the message names it."""

    exit_code = EXIT_BAD_INPUT


class ConfigError(LivedanceError, ValueError):
    """A config file or override is invalid; the message names the file and key."""

    exit_code = EXIT_CONFIG


class UsageError(LivedanceError):
    """A command-line value is out of range or inconsistent."""

    exit_code = EXIT_USAGE
