"""The browser studio (viser): one module per tab; callbacks only change requested state."""
