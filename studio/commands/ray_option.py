"""`--ray ADDRESS`, the option of every command whose work can run on a Ray cluster."""

from __future__ import annotations

import argparse

from studio.cluster.ray_pool import ADDRESS_HELP  # imports no Ray


def add_ray_option(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--ray", default=None, metavar="ADDRESS", help=f"{what}: {ADDRESS_HELP}")
