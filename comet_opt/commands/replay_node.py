"""``comet-opt replay-node``: a recorded or ETH/UCY crowd fed to the ``comet_planner`` node.

The replay itself is ROS code, so it lives in the ROS 2 bridge (:mod:`comet_opt_ros.replay`,
console script ``comet_replay``, ``ros2 run comet_opt_ros comet_replay``), above this package
in the import contract: ``comet_opt`` never imports ``comet_opt_ros``, not even lazily. This
module holds the command line (its arguments, checked and documented once, used by both entry
points) and runs the bridge's entry point as a child process with the same arguments, as
``git`` runs its ``git-*`` sub-commands. The child process is also where the ROS environment
is fixed (loopback discovery, a domain of its own) before any ROS library is loaded.
"""

from __future__ import annotations

import argparse
import math

from . import UsageError

NAME = "replay-node"
HELP = ("feed a recorded crowd (an MCAP file of 'simulate --mcap', or an ETH/UCY sequence) to "
        "the comet_planner ROS 2 node on loopback and record its commands")

#: The bridge's module that runs the replay (``python -m``), and how to install it.
ENTRY_MODULE = "comet_opt_ros.replay"
INSTALL_HINT = ("pip install 'comet-opt[ros,mcap,yaml]' and the ROS 2 bridge: "
                "pip install -e ros_bridge --no-deps --no-build-isolation")
SEQUENCES = ("eth", "hotel", "zara01")

EPILOG = """\
The node runs as its own process (python -m comet_opt_ros.planner_node, the code of
'ros2 run comet_opt_ros comet_planner') with use_sim_time: this command is its clock. The robot
is a simulated unicycle base that executes the node's commands (closed loop, --odom sim) or
the recording's own odometry (open loop, --odom recorded: the node's commands are recorded
but move nothing). The crowd is played at its recorded times, --speed times faster than real
time; the goal is sent once the node is up.

Outputs in --out (written to a temporary folder and moved into place): replay.mcap (the
node's commands, markers and diagnostics with the odometry, tf, people and goal it was fed;
ros2 bag play, Foxglove), summary.json and node.log. The summary says whether every command
kept the robot profile's limits, the smallest distance to the people, the modes and states
the node reported, why it stopped, and whether the goal was reached.

Network: the replay never leaves this computer. It sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
(whatever it was), drops ROS_STATIC_PEERS, and takes a random ROS_DOMAIN_ID in 1-100 unless
ROS_DOMAIN_ID is set; a robot driver running on this same computer in that domain would
receive the node's commands, so give the replay a domain of its own there.

Exit status: 0 when the replay ran and every command was within the limits, 1 when a command
exceeded them or the node failed, 2 for bad input (one line naming the option), 130 when
interrupted (Ctrl-C: the outputs so far are written)."""


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The replay's options (both entry points)."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EPILOG
    parser.add_argument("recording", nargs="?", metavar="RECORDING.mcap",
                        help="an MCAP recording with people (PoseArray) and odometry, e.g. "
                             "OUT/figure_dwa-comet.mcap of 'comet-opt simulate --mcap'")
    parser.add_argument("--sequence", choices=SEQUENCES,
                        help="instead of a recording: a real crowd from the shared data "
                             "(the 'replay' scenario of 'simulate': start, goal and window "
                             "drawn with --seed)")
    parser.add_argument("--seed", type=int, default=0,
                        help="--sequence: which window and crossing (default 0)")
    parser.add_argument("--data-dir", help="--sequence: the shared data directory (default "
                        "$COMET_OPT_DATA, else ../shared/data)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing --out folder (default: refuse)")
    parser.add_argument("--robot", help="TurtleBot model: the node takes config/ROBOT.yaml of "
                        "the bridge (turtlebot4, turtlebot3_burger, turtlebot3_waffle, "
                        "turtlebot2; default turtlebot4)")
    parser.add_argument("--params", metavar="FILE",
                        help="a ROS 2 parameter file for the node instead of --robot's")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                        help="one node parameter on top of the file (as 'ros2 run ... -p'; "
                             "e.g. -p planner:=mpc-comet)")
    parser.add_argument("--speed", type=_positive, default=1.0,
                        help="simulated seconds per wall-clock second (default 1.0: real "
                             "time, as on the robot)")
    parser.add_argument("--duration", type=_positive,
                        help="simulated seconds to replay at most (default: the whole crowd; "
                             "60 s for --sequence); the replay also ends 1 s after the goal "
                             "is reached")
    parser.add_argument("--goal", type=_finite, nargs=2, metavar=("X", "Y"),
                        help="goal in the odometry frame (default: the recording's "
                             "/goal_pose, or the sequence's crossing)")
    parser.add_argument("--start", type=_finite, nargs=3, metavar=("X", "Y", "HEADING"),
                        help="start pose of the simulated base (default: the recording's "
                             "first odometry, or the sequence's crossing)")
    parser.add_argument("--odom", choices=("sim", "recorded"), default="sim",
                        help="sim (default): a simulated base executes the node's commands; "
                             "recorded: replay the recording's odometry (open loop)")
    parser.add_argument("--people-topic", default="/people",
                        help="people topic in the recording (default /people)")
    parser.add_argument("--odom-topic", default="/odom",
                        help="odometry topic in the recording (default /odom)")
    parser.add_argument("--people-rate", type=_positive, default=10.0,
                        help="--sequence: people messages per second (default 10)")
    parser.add_argument("--startup-timeout", type=_positive, default=60.0,
                        help="wall seconds for the node to start and take the goal "
                             "(default 60)")
    parser.add_argument("--prog", default=None, help=argparse.SUPPRESS)


def check_source(args) -> None:
    """Exactly one crowd: a recording or ``--sequence`` (one-line errors)."""
    if (args.recording is None) == (args.sequence is None):
        raise UsageError("RECORDING.mcap or --sequence: give exactly one crowd to replay")
    if args.recording is None and args.odom == "recorded":
        raise UsageError("--odom recorded: needs a recording (a sequence has no odometry)")
    if args.params and args.robot:
        raise UsageError("--params: replaces --robot's file; give one of them")


def data_dir(args) -> str:
    """``--data-dir``, else the shared data directory ``simulate`` uses."""
    from .simulate import _default_data_dir

    return args.data_dir or _default_data_dir()


def to_argv(args) -> list[str]:
    """``args`` (parsed by :func:`add_arguments`) as the command line that parses to them."""
    argv: list[str] = [] if args.recording is None else [args.recording]
    for flag, value in (("--sequence", args.sequence), ("--data-dir", args.data_dir),
                        ("--out", args.out), ("--robot", args.robot),
                        ("--params", args.params), ("--duration", args.duration),
                        ("--prog", args.prog)):
        if value is not None:
            argv += [flag, str(value)]
    for flag, value in (("--seed", args.seed), ("--speed", args.speed),
                        ("--odom", args.odom), ("--people-topic", args.people_topic),
                        ("--odom-topic", args.odom_topic),
                        ("--people-rate", args.people_rate),
                        ("--startup-timeout", args.startup_timeout)):
        argv += [flag, repr(value) if isinstance(value, float) else str(value)]
    for flag, value in (("--goal", args.goal), ("--start", args.start)):
        if value is not None:
            argv += [flag, *(repr(float(c)) for c in value)]
    for item in args.param:
        argv += ["--param", item]
    if args.overwrite:
        argv.append("--overwrite")
    return argv


def run(args) -> int:
    import importlib.util
    import subprocess
    import sys

    check_source(args)
    if importlib.util.find_spec("comet_opt_ros") is None:
        raise UsageError(f"needs the ROS 2 bridge comet_opt_ros: {INSTALL_HINT}")
    if args.prog is None:
        args.prog = f"comet-opt {NAME}"
    import signal

    proc = subprocess.Popen([sys.executable, "-m", ENTRY_MODULE, *to_argv(args)])
    previous = signal.signal(signal.SIGTERM, lambda *_: proc.send_signal(signal.SIGTERM))
    try:
        while True:
            try:
                return proc.wait()
            except KeyboardInterrupt:    # Ctrl-C reaches the child too: it ends the replay
                continue
    finally:
        signal.signal(signal.SIGTERM, previous)
