"""Entry-point helpers: bad input ends in one clear line, not a deep traceback."""
from __future__ import annotations

import functools
import logging
import sys

from hydra.errors import InstantiationException
from omegaconf.errors import MissingMandatoryValue

from mtp.store import ShardError

log = logging.getLogger("mtp")
USER_ERRORS = (ValueError, FileNotFoundError, ShardError, MissingMandatoryValue, InstantiationException)


def clear_errors(fn):
    """Run ``fn``; a user error is printed as ``error: <message>`` and exits with status 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except USER_ERRORS as e:
            while isinstance(e, InstantiationException) and e.__cause__ is not None:
                e = e.__cause__  # Hydra wraps errors raised in constructors
            print(f"error: {str(e).strip() or type(e).__name__}", file=sys.stderr)
            sys.exit(2)

    return wrapper
