from studio.errors import StudioError


class TeleopError(StudioError):
    """A refused operator input (the arms hold still); the message says why and what is valid."""
