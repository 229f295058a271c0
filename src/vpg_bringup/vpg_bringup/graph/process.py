"""Start the node graph as a child ``vpg launch`` for the duration of a job (evaluate, train, demo).

The graph never outlives the job: it is stopped when the block ends, on Ctrl-C, on SIGTERM (turned
into KeyboardInterrupt while the graph runs, so every ``finally`` runs), and when the job dies
without a word (kill -9: the launcher has the job as its death signal's parent and stops its nodes).
"""
from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import sys
import threading
from typing import Iterator, TextIO

from vpg_bringup.graph.process_supervisor import die_with_parent


def _interrupt(signum, _frame) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


@contextlib.contextmanager
def launched_graph(graph: str = "sim", params: list[str] | None = None, record: str | None = None,
                   log_stream: TextIO | None = None, domain_id: int | None = None,
                   nodes: str | None = None, cells: int = 0, discovery_server_port: int | None = None,
                   transport: str | None = None) -> Iterator[subprocess.Popen]:
    """Runs ``vpg launch GRAPH`` on a private ROS domain (also set for this process) until the block ends.

    Node output goes to ``log_stream`` (default: discarded) so progress lines stay readable.
    ``nodes``: a comma-separated subset of the graph's nodes (`vpg launch --nodes`); ``cells`` > 0:
    that many cells under /cell_<k> with one learner (`vpg launch --cells`).
    ``discovery_server_port``: the launcher runs a Fast DDS discovery server there and this process
    uses it too (ROS_DISCOVERY_SERVER), for the rest of its life: Fast DDS reads the variable once per
    process, so a process that used a server cannot go back to multicast discovery.
    ``transport``: `vpg launch --transport`.
    """
    domain = domain_id if domain_id is not None else random.randint(120, 219)
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    argv = [sys.executable, "-m", "vpg_bringup.cli", "launch", graph, "--domain-id", str(domain)]
    for param in params or []:
        argv += ["--param", param]
    if record:
        argv += ["--record", record]
    if nodes:
        argv += ["--nodes", nodes]
    if cells:
        argv += ["--cells", str(cells)]
    if transport:
        argv += ["--transport", transport]
    if discovery_server_port is not None:
        argv += ["--start-discovery-server", str(discovery_server_port)]
        os.environ["ROS_DISCOVERY_SERVER"] = f"127.0.0.1:{discovery_server_port}"
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            stdin=subprocess.DEVNULL, start_new_session=True, errors="replace",
                            preexec_fn=die_with_parent)
    on_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _interrupt) if on_main_thread else None
    tail: list[str] = []

    def relay():
        for line in proc.stdout:
            tail.append(line)
            del tail[:-200]
            if log_stream is not None:
                log_stream.write(line)
                log_stream.flush()

    threading.Thread(target=relay, daemon=True).start()
    try:
        yield proc
    except Exception:
        if proc.poll() is not None:
            sys.stderr.write("".join(tail[-40:]))
        raise
    finally:
        if on_main_thread:
            signal.signal(signal.SIGTERM, previous)
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
