"""The one exception hierarchy of factsdse.

Every error the package raises on purpose derives from :class:`FactsdseError`, and
falls in one of two families, which the command line maps to its exit status:

- :class:`BadInputError` (a ``ValueError``): the user's data, file or argument is
  wrong; the message names the file, field, row, bus or device at fault.  Exit 2.
- :class:`NumericalFailure` (an ``ArithmeticError``): the input is well-formed but
  the computation failed (a power flow diverged, a Jacobian is singular, a
  synthesis stalled).  Exit 3.

Anything else that escapes (``TypeError``, ``KeyError``, ``AttributeError`` ...) is a
programming error and stays a traceback.  The classes live in ``cases`` because it
is the lowest layer: every other package may import it.

The subclasses keep their built-in bases, so ``except ValueError`` in older user
code keeps catching bad input.
"""

__all__ = ["FactsdseError", "BadInputError", "CaseDataError", "NumericalFailure", "user_path_error"]


class FactsdseError(Exception):
    """Base of every error factsdse raises on purpose."""


class BadInputError(FactsdseError, ValueError):
    """The user's input (a file, a field, an argument) is missing, malformed or out of range."""


class CaseDataError(BadInputError):
    """Case data that is missing, malformed or outside its valid range."""


class NumericalFailure(FactsdseError, ArithmeticError):
    """A computation on valid input failed: divergence, singular matrix, failed synthesis."""


def user_path_error(exc: OSError, what: str = "") -> BadInputError:
    """Return a :class:`BadInputError` for an ``OSError`` raised on a path the user gave.

    The message names the path and says what is wrong with it in words
    (permission denied, is a folder, exists, ...), e.g.
    ``output file /tmp/x.json: permission denied``.

    Parameters
    ----------
    exc : OSError
        The error; its ``filename`` is the path named in the message.
    what : str
        What the path is for the user (``"output file"``), put before it; empty: the path alone.
    """
    path = exc.filename if exc.filename is not None else "?"
    reason = (exc.strerror or str(exc)).lower()
    head = f"{what} {path}" if what else str(path)
    return BadInputError(f"{head}: {reason}")
