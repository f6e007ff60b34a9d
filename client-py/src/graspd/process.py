"""Runs a local ``graspd serve`` process on free loopback ports: for the demo, the end-to-end
tests and benchmarks. Stopping sends SIGTERM and waits, so in-flight calls drain."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path
from types import TracebackType
from typing import Unpack

from graspd.client import Client, ClientOptions

__all__ = ["ServerProcess", "default_binary", "free_port", "load_generator"]

REPO_ROOT = Path(__file__).resolve().parents[3]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def default_binary() -> Path:
    """``$GRASPD_BIN``, else the repository's release build when present, else the debug one."""
    env = os.environ.get("GRASPD_BIN")
    if env:
        return Path(env)
    release = REPO_ROOT / "target" / "release" / "graspd"
    debug = REPO_ROOT / "target" / "debug" / "graspd"
    return release if release.exists() and not debug.exists() else debug


def load_generator(binary: Path) -> Path:
    """The ``graspd-load`` built beside the server ``binary``; ``FileNotFoundError`` without it."""
    load = binary.parent / "graspd-load"
    if not load.exists():
        raise FileNotFoundError(f"{load} not found: build it with `make release`")
    return load


class ServerProcess:
    """A ``graspd serve`` child process; use as a context manager.

    Extra flags go in ``args`` (e.g. ``["--concurrency-limit", "2"]``); stderr is kept in
    ``log_path`` for post-mortems. ``client_options`` are the :class:`graspd.Client` options
    the start-up health check and :meth:`client` use (``tls_ca``, ``token``, … for a server
    started with TLS or tokens).
    """

    def __init__(
        self,
        *,
        binary: Path | None = None,
        args: list[str] | None = None,
        log_path: Path | None = None,
        models_dir: Path | None = None,
        robots_dir: Path | None = None,
        startup_timeout: float = 60.0,
        client_options: ClientOptions | None = None,
    ) -> None:
        self.binary = binary or default_binary()
        self.port = free_port()
        self.metrics_port = free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.metrics_url = f"http://127.0.0.1:{self.metrics_port}/metrics"
        self.args = list(args or [])
        self.models_dir = models_dir or REPO_ROOT / "models"
        self.robots_dir = robots_dir or REPO_ROOT / "robots"
        tmp = Path(os.environ.get("TMPDIR", "/tmp"))
        self.log_path = log_path or tmp / f"graspd-{self.port}.log"
        self.startup_timeout = startup_timeout
        self.client_options: ClientOptions = client_options or {}
        self.process: subprocess.Popen[bytes] | None = None

    def start(self) -> ServerProcess:
        if not self.binary.exists():
            raise FileNotFoundError(f"{self.binary} not found: build it with `make build`")
        command = [
            str(self.binary), "serve",
            "--listen", self.address,
            "--metrics-listen", f"127.0.0.1:{self.metrics_port}",
            "--models-dir", str(self.models_dir),
            "--robots-dir", str(self.robots_dir),
            *self.args,
        ]
        log = self.log_path.open("wb")
        env = {k: v for k, v in os.environ.items() if k != "LD_LIBRARY_PATH"}
        self.process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env)
        log.close()
        deadline = time.monotonic() + self.startup_timeout
        with Client(self.address, **self.client_options) as client:
            while True:
                if self.process.poll() is not None:
                    raise RuntimeError(f"graspd exited with {self.process.returncode}; log:\n"
                                       f"{self.log()}")
                try:
                    client.wait_until_serving(timeout=0.5)
                    return self
                except TimeoutError:
                    if time.monotonic() > deadline:
                        self.kill()
                        raise RuntimeError(f"graspd did not start; log:\n{self.log()}") from None

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def client(self, **options: Unpack[ClientOptions]) -> Client:
        """A client of this server; ``options`` are :class:`graspd.Client`'s (``timeout``, …),
        over the ``client_options`` the server was started with."""
        merged: ClientOptions = {**self.client_options, **options}
        return Client(self.address, **merged)

    def hangup(self) -> None:
        """Sends SIGHUP: the server re-reads its token file and reloads its models."""
        if self.process and self.process.poll() is None:
            self.process.send_signal(signal.SIGHUP)

    def terminate(self) -> None:
        """Sends SIGTERM (graceful shutdown) without waiting."""
        if self.process and self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)

    def wait(self, timeout: float = 30.0) -> int:
        assert self.process is not None
        return self.process.wait(timeout=timeout)

    def kill(self) -> None:
        if self.process and self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=10)

    def stop(self, timeout: float = 30.0) -> int | None:
        """SIGTERM, then wait; SIGKILL if it does not stop in time. Returns the exit code."""
        if self.process is None:
            return None
        self.terminate()
        try:
            return self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            return self.process.returncode

    def __enter__(self) -> ServerProcess:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
