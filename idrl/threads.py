"""Torch's thread count for a process, checked alike by every command that takes `--threads`.

Every config carries `threads` (default 1): small-batch updates and policy inference ran 3 to 20
times slower on two threads than on one on the 2-core machine this was built on, so a second core
goes to a second process instead. It lives here, beside neither the data nor the training layer,
because both take the option.
"""

from idrl.errors import IdrlError


def check_threads(threads: int) -> int:
    """`threads`, or `IdrlError` unless it is a positive integer (torch's own error is a traceback)."""
    if not isinstance(threads, int) or threads < 1:
        raise IdrlError(f"--threads must be at least 1, got {threads!r}")
    return threads
