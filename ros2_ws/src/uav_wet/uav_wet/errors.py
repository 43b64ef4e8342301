"""Errors a user can cause (bad files, bad values): the CLI prints them as one line."""


class UserError(ValueError):
    """Bad input from the user; the message names what was wrong and what is allowed."""
