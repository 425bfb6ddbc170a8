"""Prefect's temporary API server, started as a command begins rather than at its first flow.

Without PREFECT_API_URL, Prefect boots a server process (uvicorn running Prefect's own app) on
the first flow call, and waits several seconds for it.  Starting that same process before the
command imports torch, open3d and the flows lets both use a core each: the command then finds
the server ready, or nearly.  The process is stopped when the command exits, and on Linux also
when the command is killed.
"""

from __future__ import annotations

import atexit
import ctypes
import ctypes.util
import importlib.util
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

_OWN_URL_VAR = "BRIDGENAV_OWN_PREFECT_API"


class PrefectServerError(RuntimeError):
    pass


class EarlyServer:
    """One uvicorn process serving ``prefect.server.api.server:create_app`` on a free port."""

    def __init__(self, process: subprocess.Popen[bytes], api_url: str, timeout_s: float) -> None:
        self.process = process
        self.api_url = api_url
        self.timeout_s = timeout_s
        self.ready = False

    def wait_ready(self) -> None:
        """Block until the server answers its health check (or fail naming why)."""
        deadline = time.monotonic() + self.timeout_s
        while not self.ready:
            code = self.process.poll()
            if code is not None:
                raise PrefectServerError(f"Prefect's temporary server exited with code {code}")
            try:
                with urllib.request.urlopen(f"{self.api_url}/health", timeout=2) as response:
                    self.ready = response.status == 200
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                pass
            if not self.ready:
                if time.monotonic() > deadline:
                    raise PrefectServerError(
                        f"Prefect's temporary server at {self.api_url} did not answer within "
                        f"{self.timeout_s:.0f} s"
                    )
                time.sleep(0.05)

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


_SERVER: EarlyServer | None = None


_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """In the server process, before it runs: on Linux, ask for SIGTERM when the command that
    started it dies, however it dies (a SIGKILLed command runs no atexit handler)."""
    name = ctypes.util.find_library("c")
    if name is not None:
        ctypes.CDLL(name).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _prefect_site_dir() -> Path:
    spec = importlib.util.find_spec("prefect")
    if spec is None or spec.origin is None:
        raise PrefectServerError("prefect is not installed")
    return Path(spec.origin).resolve().parents[1]


def start_early(timeout_s: float = 60.0) -> EarlyServer | None:
    """Start the server and point PREFECT_API_URL at it; None (nothing started) when the user
    has a server of their own or Prefect is already imported (its settings are then fixed)."""
    global _SERVER
    if _SERVER is not None:
        return _SERVER
    if os.environ.get("PREFECT_API_URL") or "prefect" in sys.modules:
        return None
    port = _free_port()
    process = subprocess.Popen(
        [
            sys.executable, "-m", "uvicorn",
            "--app-dir", str(_prefect_site_dir()),
            "--factory", "prefect.server.api.server:create_app",
            "--host", "127.0.0.1", "--port", str(port),
            "--log-level", "error", "--lifespan", "on",
        ],
        env={
            **os.environ,
            "PREFECT_UI_ENABLED": "0",
            "PREFECT__SERVER_EPHEMERAL": "1",
            "PREFECT__SERVER_FINAL": "1",
        },
        preexec_fn=_die_with_parent if sys.platform == "linux" else None,
    )
    api_url = f"http://127.0.0.1:{port}/api"
    os.environ["PREFECT_API_URL"] = api_url
    os.environ[_OWN_URL_VAR] = api_url
    _SERVER = EarlyServer(process, api_url, timeout_s)
    atexit.register(_SERVER.stop)
    return _SERVER


def own_server_url() -> str | None:
    """The API URL of the server a bridgenav command started (inherited by its children)."""
    return os.environ.get(_OWN_URL_VAR)


def wait_ready() -> None:
    """Before the first flow call: wait for the early server, if one was started."""
    if _SERVER is not None:
        _SERVER.wait_ready()
