"""The studio's error root. The CLI turns these into one line on stderr and exit code 2."""


class StudioError(Exception):
    """Bad input or a state the user can fix.

    The message says what was wrong and what is accepted.
    """


class StudioInputError(StudioError, ValueError):
    """A configuration value out of range (a sensor, a thermal camera, a file's content)."""
