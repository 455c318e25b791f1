"""`safenight studio`: serve the browser studio (viser) on 127.0.0.1:8080.

Ctrl-C or SIGTERM finalises an open recording, stops a training child and rollouts, and exits.
"""

from __future__ import annotations

import argparse
import logging
import signal
from typing import TYPE_CHECKING, Any

from studio.commands.recording_option import add_raw_every

if TYPE_CHECKING:
    from studio.hardware.bench import BenchConfig, MasterSpec
    from studio.hardware.franka_leader import FrankaLeader
    from studio.hardware.franka_slave import FrankaSlave

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")


def register(sub: Any) -> None:
    p = sub.add_parser("studio", help="serve the browser studio")
    p.add_argument("--host", default="127.0.0.1", help="bind address (default: this machine only)")
    p.add_argument("--port", type=_port, default=8080)
    p.add_argument(
        "--pane-port",
        type=_port,
        default=None,
        help="port of the live camera panes' stream (default: --port + 1; a free one if taken)",
    )
    p.add_argument("--scenario", default="hot_cold")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--data", default="data", help="data directory (episodes, replays, runs)")
    p.add_argument(
        "--bench",
        default=None,
        help="bench description file (TOML, docs/hardware.md): real or synthetic cameras, and a "
        "real master arm, in place of the simulator's (default: all simulated)",
    )
    add_raw_every(p)
    p.set_defaults(func=run)


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is not a TCP port (an integer in 1..65535)")
    return port


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    from recorder import RecorderConfig
    from studio.app.server import StudioServer
    from studio.sim.scenarios import scenario_class
    from studio.sim.scene import WorldConfig

    scenario_class(args.scenario)
    bench, leader, slave = None, None, None
    if args.bench is not None:
        from studio.hardware.bench import load

        bench = load(args.bench)
        if bench.arm.backend == "franka":
            slave = _real_slave(bench, args.scenario)
        if bench.master.backend == "franka":
            try:
                leader = _real_master(bench.master)
            except Exception:
                if slave is not None:
                    slave.stop()
                raise
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if args.host not in LOCAL_HOSTS:
        print(
            f"WARNING: serving on {args.host}: the studio has no authentication; anyone who can "
            "reach this address can drive the robot and read and delete recordings",
            flush=True,
        )
    signal.signal(signal.SIGTERM, _interrupt)
    app = StudioServer(
        host=args.host,
        port=args.port,
        config=WorldConfig(args.scenario, seed=args.seed),
        data_dir=args.data,
        pane_port=args.pane_port,
        bench=bench,
        recorder=RecorderConfig(raw_every=args.raw_every),
        leader=leader,
        slave=slave,
    )
    print(
        f"Safe-Night Studio on http://{args.host}:{args.port} (data in {app.data.root}; "
        "Ctrl+C to stop)\n"
        f"  camera panes stream from port {app.panes.port} (forward it too when tunnelling)\n"
        f"  a browser without a GPU draws the 3D view faster at "
        f"http://{args.host}:{args.port}/?fixedDpr=0.5",
        flush=True,
    )
    try:
        app.serve_forever()
    except KeyboardInterrupt:
        print("stopping: saving any open recording", flush=True)
    finally:
        if leader is not None:
            leader.stop()
        if slave is not None:
            slave.stop()
    return 0


def _real_slave(bench: BenchConfig, scenario: str) -> FrankaSlave:
    """The bench's slave Franka under its safety filter, its 1 kHz loop running (one line if
    the filter must not start or the arm cannot be reached)."""
    from studio.hardware import HardwareError
    from studio.hardware.franka import connect
    from studio.hardware.franka_leader import FrankaHand, connect_hand
    from studio.hardware.franka_slave import FrankaSlave
    from studio.hardware.safety import bench_filter
    from studio.sim.scenarios import scenario_class

    spec, cell = bench.arm, bench.workcell
    assert spec.ip is not None and cell is not None  # the bench file requires both
    tool = scenario_class(scenario).end_effector
    if cell.end_effector != tool:
        raise HardwareError(
            f"the bench's [workcell] is for the {cell.end_effector}, the scenario {scenario!r} "
            f"uses the {tool}: the filter would guard the wrong tool; accepted: a scenario with "
            f"the {cell.end_effector} or a [workcell] for the {tool}"
        )
    safety = bench_filter(bench)  # before connecting: a wrong workcell never moves the arm
    robot = connect(spec.ip, timeout_s=spec.connect_timeout_s)
    hand = None
    if spec.hand:
        hand = FrankaHand(connect_hand(spec.ip, timeout_s=spec.connect_timeout_s))
    return FrankaSlave(robot, safety=safety, hand=hand).start()


def _real_master(spec: MasterSpec) -> FrankaLeader:
    """The bench's master Franka, read while a person guides it (one line if it cannot be)."""
    from studio.hardware.franka import connect
    from studio.hardware.franka_leader import FrankaLeader

    assert spec.ip is not None  # the bench file requires it for a franka master
    # reading needs no real-time kernel (only a control loop does: the slave's)
    robot = connect(spec.ip, timeout_s=spec.connect_timeout_s, realtime=False)
    return FrankaLeader(robot, rate_hz=spec.rate_hz).start()
