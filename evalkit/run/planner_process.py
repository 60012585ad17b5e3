"""The planner in a supervised process of its own, behind a watchdog that is a hard limit.

The agent is built, initialised and called in a child process (a fresh interpreter, started with the parent's
``sys.path`` and environment: nothing of the parent's threads or state is inherited, and unlike multiprocessing's
``spawn`` the caller's ``__main__`` is never re-run, so a script or notebook without a main guard works); the worker
sends it one request at a time over a pipe and waits at most the limit for the
answer. A planner that overruns (``except Exception:`` swallowing a signal, a C-level deadlock, its own timers),
calls ``sys.exit`` or ``os._exit``, or crashes the interpreter costs only its scene: the child is killed, the scene
is marked invalid with the reason, and a fresh child is started (built and initialised again, under the
initialisation limit) for the next scene. Nothing the planner does can reach the scene that is scored: it gets a
copy through the pipe.

Every call is seeded from the run's seed and the scene's token alone (:func:`seed_everything`), so a stochastic
planner's plan for a scene does not depend on what it planned before or on whether its process was restarted.
What a planner keeps in memory between calls is lost at a restart; evalkit's scores assume a plan depends only on
the agent input (as NAVSIM's do).
"""

from __future__ import annotations

import json
import random
import signal
import socket
import subprocess
import sys
import time
import zlib
from dataclasses import dataclass
from multiprocessing.connection import Connection

import numpy as np

from evalkit.agents.base import call_agent
from evalkit.agents.registry import AgentSpecError, resolve_agent
from evalkit.core.types import TrajectoryError, plan_poses

KILL_GRACE_S = 2.0
"""How long a child asked to terminate gets before it is killed."""
MAX_FAILED_STARTS = 3
"""After this many restarts in a row that fail, a worker stops restarting and marks its remaining scenes invalid."""


class AgentError(RuntimeError):
    """The agent cannot be built or started (raised, exited, hung); the message names the agent and what failed."""


@dataclass(frozen=True)
class AgentInfo:
    """What the worker needs to know about the agent without holding it."""

    name: str
    cameras: tuple[str, ...]
    history_frames: int
    """Camera history frames the agent reads; 0 when it names no cameras."""
    requires_scene: bool
    forecasts: bool
    """Whether the agent has a ``forecast(agent_input)`` (GeoWAM's geometry forecast, for recordings)."""


def load_agent(spec: str, params: dict | None = None):
    """The agent of a registry name or ``package.module:Class``, a NAVSIM-shaped one adapted to evalkit's interface
    (:mod:`evalkit.navsim_compat`, imported only then: it needs torch)."""
    agent = resolve_agent(spec, params)
    if callable(getattr(agent, "get_sensor_config", None)):
        from evalkit.navsim_compat import as_evalkit_agent

        agent = as_evalkit_agent(agent)
    return agent


def seed_everything(seed: int, key: str) -> None:
    """The global generators a planner may draw from, seeded from the run's seed and ``key`` (the scene) alone."""
    value = zlib.crc32(f"{seed}:{key}".encode())
    random.seed(value)
    np.random.seed(value)
    if "torch" in sys.modules:  # a planner that uses torch has imported it; others do not pay for the import
        sys.modules["torch"].manual_seed(value)


def _what(exc: BaseException) -> str:
    if isinstance(exc, SystemExit):
        return f"called sys.exit({exc.code!r})"
    return f"raised {type(exc).__name__}: {exc}"


def _describe(agent) -> AgentInfo:
    sensors = agent.sensor_config() if callable(getattr(agent, "sensor_config", None)) else None
    cameras = tuple(str(c) for c in sensors.cameras) if sensors is not None else ()
    frames = int(sensors.history_frames) if sensors is not None and cameras else 0
    return AgentInfo(
        str(agent.name()),
        cameras,
        frames,
        bool(getattr(agent, "requires_scene", False)),
        callable(getattr(agent, "forecast", None)),
    )


_BOOT = (
    "import sys, json; sys.path[:] = json.loads(sys.argv[2]); "
    "from evalkit.run.planner_process import _child_main; _child_main(int(sys.argv[1]))"
)


def _child_main(fd: int) -> None:
    """The child's entry point: the request pipe is ``fd``; the first message names the agent."""
    try:  # Linux: die with the worker even when hung in native code (a hung child never reads the closed pipe)
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    conn = Connection(fd)
    spec, params = conn.recv()
    _serve(conn, spec, params)


def _serve(conn, spec: str, params: dict) -> None:
    """The child: build the agent, then answer requests until the pipe closes. Every answer is ("ok", value) or
    ("error", reason); the planner's own return value never crosses the pipe, only the poses made of it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle; it then stops this process
    try:
        agent = load_agent(spec, params)
        conn.send(("ok", _describe(agent)))
    except AgentSpecError as exc:  # a bad name or parameter: its message names the agent and what was expected
        conn.send(("error", str(exc)))
        return
    except BaseException as exc:  # noqa: BLE001 - whatever the agent does, the worker gets a reason, not a hang
        conn.send(("error", f"agent {spec!r}: building it {_what(exc)}"))
        return
    while True:
        try:
            op, payload = conn.recv()
        except (EOFError, OSError):
            return
        try:
            if op == "initialize":
                if callable(getattr(agent, "initialize", None)):
                    agent.initialize()
                answer = ("ok", None)
            elif op == "plan":
                agent_input, scene, seed, key = payload
                seed_everything(seed, key)
                start = time.perf_counter()
                try:
                    returned = call_agent(agent, agent_input, scene)
                except BaseException as exc:  # noqa: BLE001
                    answer = ("ok", (f"agent {_what(exc)}", (time.perf_counter() - start) * 1e3))
                else:
                    latency_ms = (time.perf_counter() - start) * 1e3
                    try:
                        answer = ("ok", (plan_poses(returned), latency_ms))
                    except TrajectoryError as exc:
                        answer = ("ok", (f"agent returned an unusable plan: {exc}", latency_ms))
            elif op == "forecast":
                answer = ("ok", agent.forecast(payload))
            else:
                answer = ("error", f"agent {spec!r}: unknown request {op!r}")
        except BaseException as exc:  # noqa: BLE001
            answer = ("error", f"agent {spec!r}: {op} {_what(exc)}")
        try:
            conn.send(answer)
        except Exception as exc:  # an answer that cannot be pickled
            conn.send(("error", f"agent {spec!r}: {op}: its result cannot be sent back ({type(exc).__name__}: {exc})"))


class PlannerProcess:
    """One agent in a supervised child process. ``start()`` builds and initialises it (raising :class:`AgentError`
    on any failure); ``plan()`` never raises for anything the planner does: it returns the poses or a reason."""

    def __init__(self, spec: str, params: dict | None, call_timeout_s: float | None, init_timeout_s: float | None):
        self.spec, self.params = spec, dict(params or {})
        self.call_timeout_s, self.init_timeout_s = call_timeout_s, init_timeout_s
        self.info: AgentInfo | None = None
        self.restarts = 0
        self._process = None
        self._conn = None
        self._failed_starts = 0
        self._last_start_error = ""

    # --- the child's life ---------------------------------------------------------------------------------------
    def start(self) -> AgentInfo:
        """Build and initialise the agent in a fresh child, each within the initialisation limit."""
        self.close()
        ours, theirs = socket.socketpair()
        with theirs:
            self._process = subprocess.Popen(
                [sys.executable, "-c", _BOOT, str(theirs.fileno()), json.dumps(sys.path)],
                pass_fds=(theirs.fileno(),),
                stdin=subprocess.DEVNULL,
            )
        self._conn = Connection(ours.detach())
        try:
            self._conn.send((self.spec, self.params))
            self.info = self._request(None, self.init_timeout_s, "building the agent")
            self._request(("initialize", None), self.init_timeout_s, "initialize()")
        except AgentError:
            self.close()
            raise
        return self.info

    @property
    def alive(self) -> bool:
        return self._process is not None and self._process.poll() is None

    def close(self) -> None:
        """Stop the child (terminate, then kill after :data:`KILL_GRACE_S`)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._process is not None:
            if self._process.poll() is None:
                self._process.terminate()
                try:
                    self._process.wait(KILL_GRACE_S)
                except subprocess.TimeoutExpired:
                    self._process.kill()
                    self._process.wait()
            self._process = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _request(self, message, timeout_s: float | None, what: str):
        """Send ``message`` (None: only wait for the greeting) and the child's answer; AgentError on error, on a
        dead child or when no answer comes within ``timeout_s`` (the child is killed then)."""
        try:
            if message is not None:
                self._conn.send(message)
            ready = self._conn.poll(timeout_s)
        except (BrokenPipeError, EOFError, OSError):
            ready = True  # the child is gone; recv reports how
        if not ready:
            self.close()
            raise AgentError(f"agent {self.spec!r}: {what} timed out after {timeout_s:g} s; its process was killed")
        try:
            status, value = self._conn.recv()
        except (EOFError, OSError):
            code = self._exit_code()
            self.close()
            raise AgentError(f"agent {self.spec!r}: its process exited with code {code} during {what}") from None
        if status != "ok":
            raise AgentError(value)
        return value

    def _exit_code(self):
        if self._process is None:
            return None
        try:
            return self._process.wait(KILL_GRACE_S)
        except subprocess.TimeoutExpired:
            return None

    # --- calls --------------------------------------------------------------------------------------------------
    def plan(self, agent_input, scene, seed: int, key: str):
        """(poses (8, 3) or a failure reason, latency [ms]) of one planner call; restarts a dead child first."""
        if not self.alive:
            reason = self._restart()
            if reason is not None:
                return reason, 0.0
        start = time.perf_counter()
        try:
            value = self._request(
                ("plan", (agent_input, scene, seed, key)), self.call_timeout_s, "compute_trajectory()"
            )
        except AgentError as exc:
            elapsed_ms = (time.perf_counter() - start) * 1e3
            self.close()  # whatever state the child is in (hung, dead, confused), the next scene gets a fresh one
            return f"{exc}; restarted for the next scene", elapsed_ms
        return value

    def forecast(self, agent_input):
        """The agent's ``forecast(agent_input)``, or None where it fails (recordings then show no forecast)."""
        if not self.alive and self._restart() is not None:
            return None
        try:
            return self._request(("forecast", agent_input), self.call_timeout_s, "forecast()")
        except AgentError:
            self.close()
            return None

    def _restart(self) -> str | None:
        """Start a fresh child; None when it works, else the reason (and no more tries after too many failures)."""
        if self._failed_starts >= MAX_FAILED_STARTS:
            return f"agent could not be restarted ({self._failed_starts} tries): {self._last_start_error}"
        try:
            self.start()
        except AgentError as exc:
            self._failed_starts += 1
            self._last_start_error = str(exc)
            return f"agent could not be restarted: {exc}"
        self._failed_starts = 0
        self.restarts += 1
        return None
