"""Exports of recorded episodes to the formats people train with."""
