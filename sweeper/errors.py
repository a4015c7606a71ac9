"""User-facing errors: the CLI prints their one-line message and exits with code 2."""


class UsageError(Exception):
    """Bad input from the user: the message names what is wrong and what is allowed."""
