"""One module per `safenight` sub-command; each exposes `register(subparsers)`."""
