"""The recorder's error root. Every error the recorder raises names what was wrong and the fix."""


class RecorderError(Exception):
    """Base of all recorder errors (bad input, unreadable episode, misuse of the lifecycle)."""


class RecordingStoppedError(RecorderError):
    """Recording stopped early (slow or full disk); the file written so far is kept."""


class EpisodeFileError(RecorderError):
    """An episode file cannot be read as it is (empty, not MCAP, truncated, unknown schema)."""


class CatalogError(RecorderError):
    """The catalog has no such episode, or was asked for a value it does not accept."""


class RecorderInputError(RecorderError, ValueError):
    """A value the recorder does not accept (a config field, a label, a trim, a format): the
    message names it and what is accepted."""
