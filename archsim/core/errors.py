"""Errors that archsim reports to its user as one line, never as a traceback.

Every error a user can cause (a bad config, a bad trace, an unwritable output folder) is an
ArchsimError whose message already says where (file:line, or the dotted config key) and what was
expected. The command line prints the message and exits non-zero; anything else is a bug in archsim.
"""


class ArchsimError(Exception):
    """An error caused by the user's input, reported as one line."""


class ConfigError(ArchsimError):
    """A config file or --set override is wrong: unknown key, wrong type, out of range."""


class TraceError(ArchsimError):
    """A trace is wrong: bad header, unknown command, wrong arguments, missing array."""


class FixedPointError(ArchsimError):
    """Fixed-point values of different formats were mixed, or a value cannot be represented."""


class CaptureError(ArchsimError):
    """An apitrace capture cannot be read (damaged, not a capture) or imported (--strict)."""


class OutputError(ArchsimError):
    """The results folder cannot be written."""


class ReportError(ArchsimError):
    """A results folder to report on is damaged: a sweep.json or result.json that is not what archsim wrote."""


def read_user_file(path, shown: str, kind: str, error: type[ArchsimError]) -> str:
    """The text of a file the user named (a trace, a sweep), or one line: `shown: no such KIND file`,
    or why it cannot be read (permissions, not UTF-8)."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{shown}: no such {kind} file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise error(f"{shown}: cannot read the {kind} file: {e}") from None
