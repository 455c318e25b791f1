"""`safenight studio`: serve the browser studio (viser) on 127.0.0.1:8080."""

from __future__ import annotations

import argparse
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser("studio", help="serve the browser studio")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8080)
    p.add_argument("--scenario", default="hot_cold")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from studio.app.server import StudioServer
    from studio.sim.scenarios import scenario_class
    from studio.sim.scene import WorldConfig

    scenario_class(args.scenario)
    app = StudioServer(
        host=args.host, port=args.port, config=WorldConfig(args.scenario, seed=args.seed)
    )
    print(f"Safe-Night Studio on http://{args.host}:{args.port} (Ctrl+C to stop)", flush=True)
    app.serve_forever()
    return 0
