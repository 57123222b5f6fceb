"""`studio run [DEVICE]`: the live studio in the browser (no DEVICE: the simulated board)."""

from __future__ import annotations

import argparse
import atexit
import logging
import os
import signal
import socket
import sys
import threading
import time
import webbrowser

from studio.commands._values import positive_number
from studio.errors import StudioError

NAME = "run"
OUTPUTS = ("rerun",)
HELP = "Run the live studio on a device (default: the simulated board, sim://) and serve the web view."

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
SHUTDOWN_S = 2.5
"""How long a Ctrl-C or SIGTERM may take to stop every board, recording and listener, s."""
FORCED_EXIT_S = 3.0
"""After this long (s) from the first signal the process exits regardless: shutdown is bounded."""
CLOSE_AT_LEAST_S = 0.5
"""The least time the boards are given to stop, s, however late the display loop saw the signal."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("device", nargs="*", default=["sim://"],
                   help="device URL(s) (default sim://); several devices are shown side by side; see `studio ports`")
    add_server_arguments(p)


def add_server_arguments(p: argparse.ArgumentParser) -> None:
    """The options `run` and `replay` share: dialect, where to serve, the initial fusion view."""
    p.add_argument("--dialect", default="auto", choices=("auto", "native", "nxp", "motioncal", "hid"),
                   help="wire protocol (default: auto-detect, or the transport's own)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to serve on (default 127.0.0.1; anything wider is reachable from the network)")
    p.add_argument("--port", type=int, default=8080, help="port to serve on (default 8080; 0 picks a free one)")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser window")
    p.add_argument("--rerun", metavar="FILE.rrd", help="also write the live session to a rerun recording")
    p.add_argument("--demo", action="store_true",
                   help="kiosk view for customers: the 3D pose full screen with large yaw/pitch/roll; keys H "
                        "(controls), D (heading dial) and Q (viewer link as a QR code); auto-reconnect")
    p.add_argument("--dial", action="store_true", help="with --demo: open with the heading dial shown")
    p.add_argument("--model", metavar="FILE", help="the board model every tab draws: a .glb, .obj or .stl "
                                                   "(default: the bundled PCB)")
    p.add_argument("--algorithm", default="kalman9", help="initial fusion algorithm (default kalman9; any of `studio fuse --help`)")
    p.add_argument("--frame", default="NED", help="initial frame: NED, Android or Win8 (default NED)")
    p.add_argument("--duration", type=positive_number, default=None, help=argparse.SUPPRESS)


def _lan_address() -> str:
    """The address other machines would use to reach this one (best effort, no traffic is sent)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # TEST-NET-1: connect() on UDP only picks a route
            return s.getsockname()[0]
        except OSError:
            return socket.gethostname()


def run_studio(args: argparse.Namespace, url: str, extra_urls: tuple[str, ...] = ()) -> int:
    from studio.serve_host import host_problem

    # Before the page and the fusion are imported (seconds on a busy machine): a bad address is refused
    # within seconds, before any board or server starts.
    if not (0 <= args.port <= 65535):
        raise StudioError(f"port {args.port} is not between 0 and 65535")
    problem = host_problem(args.host)
    if problem:
        raise StudioError(problem)

    from studio import fusion
    from studio.pipeline import Pipeline, PipelineParams
    from web.app import MAX_BOARDS, PortBusyError, StudioApp
    urls = (url, *extra_urls)
    if len(urls) > MAX_BOARDS:
        raise StudioError(f"{len(urls)} devices given; the studio shows at most {MAX_BOARDS} boards at once")
    if len(set(urls)) != len(urls):
        raise StudioError("a device is given twice; each board can be shown once")
    try:
        algorithm = fusion.canonical_algorithm(args.algorithm)
    except ValueError as exc:
        raise StudioError(str(exc))
    if args.frame not in fusion.FRAMES:
        raise StudioError(f"unknown frame {args.frame!r}; choose one of {', '.join(fusion.FRAMES)}")
    model = None
    if args.model:
        from web.models import ModelError, load_user_model

        try:
            with open(args.model, "rb") as f:
                model = load_user_model(os.path.basename(args.model), f.read())
        except (OSError, ModelError, UnicodeDecodeError) as exc:
            raise StudioError(f"cannot use the model {args.model}: {exc}")
    stop = threading.Event()
    signalled_at: list[float] = []  # the time of the first Ctrl-C or SIGTERM: the bounds count from it
    # Installed before anything starts, so a Ctrl-C or SIGTERM at any moment ends the studio cleanly.
    signal.signal(signal.SIGTERM, _stop_handler(stop, signalled_at))
    signal.signal(signal.SIGINT, _stop_handler(stop, signalled_at))
    # a simulated board is calibrated from its first sample: it knows its own iron
    params = PipelineParams(simulator_knows_its_iron=True)
    pipeline = Pipeline(params, algorithm=algorithm, frame=args.frame)
    extra = tuple(Pipeline(params, algorithm=algorithm, frame=args.frame) for _ in extra_urls)
    if args.rerun:
        from studio.export.rerun_live import RerunLiveListener

        try:
            pipeline.subscribe(RerunLiveListener(args.rerun))
        except OSError as exc:
            raise StudioError(f"cannot write {args.rerun}: {exc}")
    from web.gate import GateError

    try:
        app = StudioApp(pipeline, host=args.host, port=args.port, demo=args.demo, extra_pipelines=extra,
                        dial=args.dial, model=model)
    except (PortBusyError, GateError) as exc:
        raise StudioError(str(exc))
    except OSError as exc:
        raise StudioError(f"cannot serve on {args.host}:{args.port}: {exc}")
    pipeline.start(url, None if args.dialect == "auto" else args.dialect)
    for pipe, extra_url in zip(extra, extra_urls):
        pipe.start(extra_url, None if args.dialect == "auto" else args.dialect)
    if args.host not in LOCAL_HOSTS:
        address = _lan_address() if args.host in ("0.0.0.0", "::") else args.host
        control, viewer = app.share_on(address)
        print(f"WARNING: serving on {args.host}: anyone on your network who has the control link below can "
              f"control the board and write recordings. Share the viewer link for a read-only view.",
              file=sys.stderr, flush=True)
        print(f"Control link: {control}", flush=True)
        print(f"Viewer link (read-only): {viewer}", flush=True)
    print(f"Studio running at {app.url}", flush=True)
    if not args.no_browser:
        webbrowser.open(app.url)
    try:
        app.serve(args.duration, stop=stop)
    finally:
        # from the signal, not from when the display loop saw it (a refresh of eight boards can take a while)
        elapsed_s = time.monotonic() - signalled_at[0] if signalled_at else 0.0
        done = _exit_if_stuck(FORCED_EXIT_S - elapsed_s)
        if not app.close(max(CLOSE_AT_LEAST_S, SHUTDOWN_S - elapsed_s)):
            print("studio: warning: some boards did not stop in time", file=sys.stderr, flush=True)
        if not signalled_at:
            done.set()
    if signalled_at:
        _exit_now(0)
    return 0


def _stop_handler(stop: threading.Event, signalled_at: list[float]):
    """The first Ctrl-C or SIGTERM stops the studio cleanly (its time goes to `signalled_at`); a second
    one exits at once."""
    def handle(signum, _frame) -> None:
        if stop.is_set():
            os._exit(128 + signum)
        signalled_at.append(time.monotonic())
        stop.set()
    return handle


def _exit_now(code: int) -> None:
    """Ends the process once everything is closed, without the interpreter's teardown.

    The boards, recordings and listeners are closed by now; what is left is freeing every object of eight
    boards' pipelines (their sample backlogs, numba's and rerun's state), which took 1.3-2.9 s at a load of
    15 on two cores and pushed a SIGTERM past its 3 s. The atexit functions and the logs still run first;
    the watchdog still bounds them."""
    atexit._run_exitfuncs()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass  # a closed or broken stream: nothing more can be said on it
    os._exit(code)


def _exit_if_stuck(after_s: float) -> threading.Event:
    """Ends the process `after_s` from now unless the returned event is set first: exit is bounded."""
    done = threading.Event()

    def watchdog() -> None:
        if not done.wait(after_s):
            print("studio: error: shutdown took too long; exiting", file=sys.stderr, flush=True)
            os._exit(1)
    threading.Thread(target=watchdog, name="studio-shutdown-watchdog", daemon=True).start()
    return done


def run(args: argparse.Namespace) -> int:
    devices = args.device or ["sim://"]
    return run_studio(args, devices[0], tuple(devices[1:]))
