"""The one error type for bad input: the CLI turns it into a single line on stderr and exit code 2."""


class IdrlError(Exception):
    """A problem the user can fix: the message names the problem and the fix."""
