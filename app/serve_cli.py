"""Arguments of `wingbox serve` (kept light: the server itself is imported only to run).

Every option also comes from the environment (WINGBOX_HOST, WINGBOX_PORT, WINGBOX_VIEWER_PORT,
WINGBOX_RATE_HZ, WINGBOX_SEED, WINGBOX_DATA_DIR, WINGBOX_TOKEN, WINGBOX_CONTROL_TIMEOUT_S,
WINGBOX_WATCHDOG_S); an option given on the command line wins. The operator token comes from
WINGBOX_TOKEN only (never the command line, where `ps` would show it), or is generated.
"""

from __future__ import annotations

import sys


def add_serve_parser(sub) -> None:
    p = sub.add_parser("serve", help="start the console: API, control thread and 3D view",
                       description="Start the console in one process: the API and browser console "
                                   "(uvicorn, one worker), the control thread and the viser 3D view. "
                                   "Each option also reads WINGBOX_<NAME> from the environment.")
    p.add_argument("--host", default=None, help="address to bind the API and the viewer (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="API and console port (default 8000)")
    p.add_argument("--viewer-port", type=int, default=None, help="viser 3D view port (default 8080)")
    p.add_argument("--no-viewer", action="store_true", help="do not start the 3D view")
    p.add_argument("--rate", type=float, default=None, help="control loop rate in Hz, 10-1000 (default 100)")
    p.add_argument("--seed", type=int, default=None, help="seed of the simulated lab (default 0)")
    p.add_argument("--data-dir", default=None, help="directory for results and logs (default ./data)")
    p.add_argument("--no-auth", action="store_true",
                   help="no operator token (loopback addresses only, unless --allow-remote-no-auth)")
    p.add_argument("--allow-remote-no-auth", action="store_true",
                   help="allow --no-auth on an address other machines can reach (anyone there can move the arm)")
    p.add_argument("--control-timeout", type=float, default=None,
                   help="release control after its holder sends no command for this long, s (default 30)")
    p.add_argument("--watchdog-ms", type=float, default=None,
                   help="protective stop when a control tick's compute takes longer than this, ms (default 250)")
    p.set_defaults(func=_serve)


def settings_from_args(args, environ=None):
    from pydantic import ValidationError

    from .settings import ServiceSettings, describe_error

    try:
        return ServiceSettings.from_env(environ, host=args.host, port=args.port, viewer_port=args.viewer_port,
                                        rate_hz=args.rate, seed=args.seed, data_dir=args.data_dir,
                                        viewer=False if args.no_viewer else None,
                                        auth=False if getattr(args, "no_auth", False) else None,
                                        allow_remote_no_auth=True if getattr(args, "allow_remote_no_auth", False)
                                        else None,
                                        control_timeout_s=getattr(args, "control_timeout", None),
                                        watchdog_s=None if getattr(args, "watchdog_ms", None) is None
                                        else args.watchdog_ms / 1000.0)
    except ValidationError as exc:
        raise SystemExit(f"wingbox serve: {describe_error(exc)}") from None


def _serve(args) -> int:
    import uvicorn

    from .server import create_app

    from .security import UnsafeBinding, check_bind_policy

    settings = settings_from_args(args)
    try:
        check_bind_policy(settings.host, settings.auth, settings.allow_remote_no_auth)
    except UnsafeBinding as exc:
        raise SystemExit(f"wingbox serve: {exc}") from None
    # The control thread shares the interpreter with uvicorn and viser: a short switch interval
    # hands it the GIL soon after its sleep ends (measured in `wingbox bench --live`). At most a
    # tenth of the loop period, so a 1 kHz loop waits at most 0.1 ms for it.
    sys.setswitchinterval(min(settings.switch_interval_s, 0.1 / settings.rate_hz))
    app = create_app(settings)
    auth = app.state.auth
    print(f"Wingbox console: {auth.console_url(f'http://{settings.host}:{settings.port}')}  (API docs at /docs)",
          flush=True)
    if auth.enabled:
        print("Operator token: in the URL above; motion and settings commands need 'Authorization: Bearer "
              "<token>' (set WINGBOX_TOKEN to choose it). Stop and e-stop need none.", flush=True)
    else:
        print("Operator auth is OFF (--no-auth): anyone who can reach this address can move the arm.", flush=True)
    if settings.viewer:
        print(f"3D viewer:       http://{settings.host}:{settings.viewer_port}/", flush=True)
    print(f"Control loop at {settings.rate_hz:g} Hz, lab seed {settings.seed}; Ctrl-C stops the arm and exits.",
          flush=True)
    # One worker, always: a second process would be a second simulated arm.
    uvicorn.run(app, host=settings.host, port=settings.port, workers=1, log_level="warning",
                timeout_graceful_shutdown=3)
    return 0
