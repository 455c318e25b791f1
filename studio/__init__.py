"""Safe-Night Studio: the web studio that integrates simulation, recording, policy and safety."""

__version__ = "0.1.0"
