#!/usr/bin/env python3
"""Run MAVSDK-Python's official examples, unmodified, against this project's SITL, and tabulate them.

    python tools/run_mavsdk_examples.py PATH/TO/MAVSDK-Python/examples [--python VENV/bin/python]

Each example gets a fresh ``sitl run`` (plant + autopilot; by default in real time, ``--speed-factor 1``,
as a PX4 user runs them against PX4 SITL; the API link sends to 127.0.0.1:14540, where the examples
listen) and then runs with a timeout, its working folder its own (``mission_import.py`` reads
``example-mission.plan`` from there), standard input closed. The examples import ``from mavsdk import
System``: the MAVSDK-Python 3.x (gRPC) API, so ``--python`` must be a Python with ``mavsdk`` 3.x
(default: ``.venv-mavsdk3`` from ``tools/bootstrap_mavsdk3.sh``). A few examples import more
(``aioconsole``, ``anyio``, ``tqdm``, ``pyserial``); without them they are reported as needing that
package.

Results:

* ``PASS`` — exit status 0 and no traceback; for the examples that run until stopped (telemetry …, and
  ``goto.py``, which waits for Ctrl-C once its goto is under way),
  still running without a traceback after ``--stream-s`` seconds, with the output they exist to print.
* ``N/A`` — the example needs hardware or a feature this vehicle does not have (a camera, a gimbal,
  MAVLink FTP, an RTK base, a winch …); the reason is given with the line the example printed.
* ``FAIL`` / ``TIMEOUT`` — anything else, with the example's last telling line.

With lockstep (``--speed-factor 0``) the autopilot gets ``COM_DISARM_PRFLT = 60`` and ``COM_OF_LOSS_T
= 10`` (wall-clock clients, see the README). ``--isolate`` runs everything in a network namespace of
its own (root; ``unshare`` and ``ip``), so other vehicles on this machine that send to port 14540 do
not mix in. Logs of every run (the vehicle's and the example's output) go to ``--out``.

Modules: ``mavsdk_examples_rules.py`` (what each example needs, the verdicts, the table),
``mavsdk_examples_runs.py`` (the vehicle and the example, run by ``sitl.supervisor``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import sys
from dataclasses import asdict
from pathlib import Path
from typing import NoReturn

TOOLS = Path(__file__).resolve().parent
REPO = TOOLS.parent
# this checkout's packages (sitl.supervisor), and the tool's modules (also when loaded by path)
sys.path[:0] = [str(REPO), str(TOOLS)]

from mavsdk_examples_rules import (  # noqa: E402 - after the path set-up
    EXPECTATIONS,
    Expectation,
    Outcome,
    classify,
    summary,
    table,
    telling_line,
)
from mavsdk_examples_runs import ToolError, check_python, default_python, examples_in, run_one  # noqa: E402

__all__ = [
    "EXPECTATIONS",
    "Expectation",
    "Outcome",
    "ToolError",
    "classify",
    "examples_in",
    "main",
    "summary",
    "table",
    "telling_line",
]

_ISOLATED_ENV = "RUN_MAVSDK_EXAMPLES_ISOLATED"


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="run_mavsdk_examples.py", description=__doc__.splitlines()[1] if __doc__ else None
    )
    ap.add_argument("examples", type=Path, help="MAVSDK-Python's examples folder")
    ap.add_argument(
        "--python", type=Path, help="Python with mavsdk 3.x (default: .venv-mavsdk3, made if missing)"
    )
    ap.add_argument(
        "--speed-factor", type=float, default=1.0, help="sitl run's speed factor (default 1: real time)"
    )
    ap.add_argument("--timeout", type=float, default=150.0, help="seconds per example (default 150)")
    ap.add_argument(
        "--needs-timeout",
        type=float,
        default=60.0,
        help="seconds for an example that needs what the vehicle lacks (default 60)",
    )
    ap.add_argument(
        "--stream-s", type=float, default=20.0, help="seconds a streaming example runs (default 20)"
    )
    ap.add_argument("--only", action="append", default=[], help="run only this example (repeatable)")
    ap.add_argument(
        "--out", type=Path, default=Path("logs/mavsdk-examples"), help="logs and results.json here"
    )
    ap.add_argument("--seed", type=int, default=1, help="sensor-noise seed of every run")
    ap.add_argument("--isolate", action="store_true", help="run in a network namespace of its own (root)")
    return ap


def _isolate(argv: list[str]) -> NoReturn:
    """Become this tool again in a new network namespace with only the loopback, up.

    unshare execs sh, which execs python, in this very process: the tool itself, with its output, its
    exit status, and every signal sent to it (Ctrl-C, SIGTERM), with no parent left in between.
    """
    if os.geteuid() != 0 or shutil.which("unshare") is None or shutil.which("ip") is None:
        raise ToolError("--isolate needs root, unshare and ip")
    rest = [a for a in argv if a != "--isolate"]
    cmd = [
        "unshare",
        "--net",
        "--",
        "sh",
        "-c",
        'ip link set lo up && exec "$0" "$@"',
        sys.executable,
        __file__,
    ]
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execvpe("unshare", [*cmd, *rest], dict(os.environ, **{_ISOLATED_ENV: "1"}))
    except OSError as exc:
        raise ToolError(f"--isolate: {exc}") from exc


def _stopped(signum: int, frame: object) -> None:  # noqa: ARG001 - the signal handler's signature
    raise KeyboardInterrupt  # SIGTERM: the finally blocks stop the running example and vehicle


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    signal.signal(signal.SIGTERM, _stopped)
    args = build_parser().parse_args(argv)
    try:
        if args.isolate and not os.environ.get(_ISOLATED_ENV):
            _isolate(argv)
        if not args.speed_factor >= 0.0:
            raise ToolError("--speed-factor must be >= 0")
        if not (args.timeout > 0 and args.stream_s > 0 and args.needs_timeout > 0):
            raise ToolError("--timeout, --needs-timeout and --stream-s must be > 0")
        scripts = examples_in(args.examples)
        if args.only:
            unknown = sorted(set(args.only) - {p.name for p in scripts})
            if unknown:
                raise ToolError(f"--only: no example named {', '.join(unknown)} in {args.examples}")
            scripts = [p for p in scripts if p.name in args.only]
        python = args.python or default_python()
        version = check_python(python)
    except ToolError as exc:
        print(f"run_mavsdk_examples: error: {exc}", file=sys.stderr)
        return 2
    mode = "real time" if args.speed_factor == 1.0 else f"speed factor {args.speed_factor:g}"
    print(f"{len(scripts)} examples, mavsdk {version} ({python}), sitl run at {mode}", flush=True)
    outcomes: list[Outcome] = []
    interrupted = False
    try:
        for script in scripts:
            outcome = run_one(script, args, python)
            outcomes.append(outcome)
            print(
                f"{outcome.result:7} {outcome.example} ({outcome.seconds:.0f} s) {outcome.detail}", flush=True
            )
    except KeyboardInterrupt:
        interrupted = True
        print("stopped: the examples run so far", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(
        json.dumps([asdict(o) for o in outcomes], indent=1), encoding="utf-8"
    )
    print()
    print(table(outcomes))
    print()
    print(summary(outcomes))
    if interrupted:
        return 130
    return 0 if all(o.result in ("PASS", "N/A") for o in outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
