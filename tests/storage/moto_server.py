"""A local S3-protocol server for the tests: moto's standalone server on 127.0.0.1 at a
free port, started as a child process and stopped by its pid."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from dataclasses import dataclass
from pathlib import Path

START_TIMEOUT_S = 20.0
HOST = "127.0.0.1"


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind((HOST, 0))
        return int(sock.getsockname()[1])


def server_command() -> list[str] | None:
    """The moto_server of this Python's environment, or None where it is not installed."""
    beside = Path(sys.executable).with_name("moto_server")
    if beside.is_file():
        return [str(beside)]
    found = shutil.which("moto_server")
    return [found] if found else None


@dataclass
class S3Server:
    """A running server: its endpoint URL and process."""

    endpoint: str
    process: subprocess.Popen[bytes]

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def start(extra_env: dict[str, str] | None = None) -> S3Server:
    """Start a server; RuntimeError saying why where it cannot."""
    command = server_command()
    if command is None:
        raise RuntimeError("moto_server is not installed (pip install 'moto[server]', part "
                           "of the dev extra)")
    port = free_port()
    env = {**os.environ, **(extra_env or {})}
    process = subprocess.Popen([*command, "-H", HOST, "-p", str(port)], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    endpoint = f"http://{HOST}:{port}"
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"moto_server exited at start (code {process.returncode})")
        try:
            urllib.request.urlopen(f"{endpoint}/moto-api/", timeout=1)
            return S3Server(endpoint, process)
        except OSError:
            time.sleep(0.05)
    S3Server(endpoint, process).stop()
    raise RuntimeError(f"moto_server did not answer on {endpoint} within {START_TIMEOUT_S} s")
