"""Names of the temporary files isjc-cosim writes before an atomic rename.

``.NAME.isjcTTTTTTTTTTTTXXXXXXXX.tmp`` (results) or ``...part`` (tlogs): the random token
T of the writing process tree (:func:`temp_token`, handed to worker processes through
the environment), then :func:`tempfile.mkstemp`'s 8 random characters.  A folder's
marker records the tokens of the sessions that wrote into it, and only a file carrying
one of them is ever cleaned as a leftover: no name a user picks matches.
"""

from __future__ import annotations

import os
import re
import secrets

TEMP_FILE = re.compile(r"^\..+\.isjc(?P<token>[0-9a-f]{12})[a-z0-9_]{8}\.(tmp|part)$")
#: The environment variable that hands the token to worker processes.
TOKEN_ENV = "ISJC_COSIM_TEMP_TOKEN"


def temp_token() -> str:
    """This process tree's random token (12 hex digits), the same in its workers."""
    tok = os.environ.get(TOKEN_ENV, "")
    if not re.fullmatch(r"[0-9a-f]{12}", tok):
        tok = secrets.token_hex(6)
        os.environ[TOKEN_ENV] = tok
    return tok


def temp_prefix(name: str) -> str:
    """The prefix of a temporary file standing in for ``name`` (see :data:`TEMP_FILE`)."""
    return f".{name}.isjc{temp_token()}"


def is_our_temp(name: str, tokens) -> bool:
    """Whether ``name`` is a temporary file written under one of ``tokens``."""
    m = TEMP_FILE.match(name)
    return m is not None and m.group("token") in set(tokens or ())
