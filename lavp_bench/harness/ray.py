"""Run sweeps on Ray: each (instance, solver, seed) is one Ray task; the driver alone writes the db.

:class:`RayExecutor` is an :class:`lavp_bench.harness.tasks.Executor`, so :func:`lavp_bench.run_sweep`
drives it exactly like the local one: outcomes stream back as tasks finish (``ray.wait``), each
walk already route-checked and compact (the node's worker process did it, as locally), and the
driver commits the row. The same seeds give the
same rows under both executors.

Inside each Ray task, the run itself executes in a child process of the Ray worker, supervised by
the same :class:`~lavp_bench.harness.workers.ProcessExecutor` as a local sweep (one per Ray worker,
reused across its tasks). So every fault has the same meaning under both executors: a solver
that raises, aborts or is killed, that hangs past its time limit (SIGKILL, SIGTERM ignored or
not) or passes ``memory_limit`` becomes the same row with the same message, enforced on the node
that runs it, without a round trip to the driver. Ray's own fault tolerance covers what the
node-side supervisor cannot: a Ray worker or node lost mid-run is retried by Ray (``max_retries``)
and, after the last attempt, recorded as ``error``. On Ctrl-C the driver ends the Ray session it
started, which ends its tasks (see :meth:`RayExecutor.close`).

Instances travel once: the driver ``ray.put``s each distinct instance once per sweep, Ray moves it
to a node's object store once, and each Ray worker keeps the instances it has used (by content
hash and name), so a worker deserialises an instance once, not once per run.

Resources: a solver class may declare ``resources = {"num_cpus": 1, "num_gpus": 1, ...}`` (other
keys are custom Ray resources); without it a run takes one CPU. A declared GPU is requested only
when the cluster has one (so the DQN solver trains on a GPU where there is one and on a CPU
elsewhere); a request no node of the cluster can meet is recorded as an ``error`` row instead of
waiting for ever. With ``memory_limit``, each task also reserves that much of Ray's ``memory``
resource, so Ray never packs more runs on a node than their limits allow.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import sys
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Iterator, Sequence
from typing import Any

from lavp_bench.harness.rows import host_label, versions
from lavp_bench.harness.tasks import Outcome, RunTask, _describe_exception, ensure_solver, solver_ref
from lavp_bench.harness.workers import ProcessExecutor
from lavp_bench.model.errors import LavpError
from lavp_bench.model.instance import Instance
from lavp_bench.model.solver import SolverSpec, get_solver_class

#: What a run takes when its solver declares nothing.
DEFAULT_RESOURCES = {"num_cpus": 1}
#: Installing the extra (the message when Ray is missing).
INSTALL_HINT = "the ray executor needs Ray: pip install 'lavp-bench[ray]'"

# Ray errors that mean the task's worker or node was lost (Ray has retried those max_retries times).
_LOST_ERRORS = ("WorkerCrashedError", "NodeDiedError", "ObjectLostError", "OwnerDiedError", "OutOfMemoryError",
                "ObjectReconstructionFailedError", "LocalRayletDiedError", "RaySystemError", "ActorDiedError")


def import_ray():
    """``ray``, or a :class:`LavpError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise LavpError(INSTALL_HINT) from None
    return ray


def ray_available() -> bool:
    """Whether Ray can be imported here."""
    try:
        import_ray()
    except LavpError:
        return False
    return True


def solver_resources(cls: type) -> dict[str, float]:
    """A solver class's declared Ray resources (``resources`` class attribute; one CPU by default)."""
    declared = getattr(cls, "resources", None)
    return dict(declared) if declared else dict(DEFAULT_RESOURCES)


# ------------------------------------------------------------------------------ on the Ray worker

_node_state: dict[str, Any] = {"executor": None, "config": None}
_instances: OrderedDict[str, Instance] = OrderedDict()
_MAX_CACHED_INSTANCES = 64


def _cached_instance(key: str, box: list) -> Instance:
    inst = _instances.get(key)
    if inst is None:
        import ray

        inst = _instances[key] = ray.get(box[0])
        while len(_instances) > _MAX_CACHED_INSTANCES:
            _instances.popitem(last=False)
    else:
        _instances.move_to_end(key)
    return inst


def _main_module_preload() -> tuple[str, ...]:
    """The Ray worker's main module, for its forkserver to import once (each child re-imports it)."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    return (spec.name,) if spec is not None and spec.name else ("ray",)


def run_on_node(inst_key: str, inst_box: list, spec: SolverSpec, seed: int, time_limit: float | None,
                ref: tuple[str, str] | None, memory_limit: float | None, retries: int, grace: float) -> Outcome:
    """The Ray task: execute one run in this Ray worker's supervised child process; never raises.

    ``inst_box`` holds the instance's ObjectRef inside a list, so Ray does not fetch it before the
    worker's own cache has been asked.
    """
    t0 = time.perf_counter()
    try:
        instance = _cached_instance(inst_key, inst_box)
        env = {"LAVP_BENCH_HOST_PID": str(os.getpid())}
        if "CUDA_VISIBLE_DEVICES" in os.environ:  # Ray's GPU assignment for this task, passed to the child
            env["CUDA_VISIBLE_DEVICES"] = os.environ["CUDA_VISIBLE_DEVICES"]
        config = (memory_limit, retries, grace, tuple(sorted(env.items())))
        if _node_state["config"] != config:
            if _node_state["executor"] is not None:
                _node_state["executor"].close()
            _node_state["executor"] = ProcessExecutor(1, grace=grace, retries=retries, memory_limit=memory_limit,
                                                      env=env, preload=_main_module_preload(), tick=0.25)
            _node_state["config"] = config
        ensure_solver(spec.name, ref)
        runs = _node_state["executor"].run([RunTask(instance, spec, seed)], time_limit)
        try:
            _, outcome = next(runs)
        finally:
            runs.close()
        outcome.host, outcome.versions = host_label(), versions()  # rows say where their timings come from
        return outcome
    except KeyboardInterrupt:  # ray.cancel(): kill the run and its helper processes, then let Ray cancel
        if _node_state["executor"] is not None:
            _node_state["executor"].close()
        _node_state.update(executor=None, config=None)
        raise
    except Exception as e:  # the supervisor's own failure is still a row
        return Outcome(None, time.perf_counter() - t0, "error", f"on the Ray worker: {_describe_exception(e)}")


# ------------------------------------------------------------------------------------ on the driver


def _driver_paths() -> list[str]:
    """The driver's own ``sys.path`` entries (not the interpreter's), for a local instance's workers:
    solvers registered from modules the driver imports (tests, notebooks' folders) resolve there too,
    as they do in the local executor's workers."""
    prefixes = {os.path.realpath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    out = []
    for p in sys.path:
        real = os.path.realpath(p or os.getcwd())
        if os.path.isdir(real) and not any(real == q or real.startswith(q + os.sep) for q in prefixes) \
                and real not in out:
            out.append(real)
    return out


def _check_reachable(address: str, timeout: float = 10.0) -> None:
    """Fail fast on a ``HOST:PORT`` head nobody listens on (``ray.init`` retries for many minutes)."""
    if address == "auto" or address.startswith(("ray://", "local")) or ":" not in address:
        return
    host, _, port = address.rpartition(":")
    if not port.isdigit():
        return
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as e:
        raise LavpError(f"cannot reach the Ray head at {address}: {e.strerror or e} (is `ray start --head` "
                        "running there, and is the port open?)") from None


class RayExecutor:
    """Executes runs as Ray tasks (see the module docstring).

    ``address``: a cluster to join (``"auto"``, ``"ray://host:10001"``, ``"host:6379"``); without
    it a local Ray instance is started with ``num_cpus`` CPUs (default: ``max_in_flight``, else all)
    and shut down by :meth:`close`. If Ray is already initialised in this process, that session is
    used and left running. ``max_in_flight`` caps the tasks submitted at once (default: twice the
    cluster's CPUs, re-read as the cluster grows). ``retries``: Ray retries of a task whose worker
    or node was lost, and node-side retries of a run whose process died. ``memory_limit`` (MiB) and
    ``grace`` (s) as in :class:`~lavp_bench.harness.workers.ProcessExecutor`. ``init_kwargs`` go to
    ``ray.init``.
    """

    def __init__(self, address: str | None = None, *, num_cpus: int | None = None, max_in_flight: int | None = None,
                 retries: int = 1, memory_limit: float | None = None, grace: float = 2.0,
                 init_kwargs: dict[str, Any] | None = None):
        self.ray = import_ray()
        if memory_limit is not None and memory_limit <= 0:
            raise ValueError(f"memory_limit must be positive (MiB), got {memory_limit}")
        self.address, self.num_cpus, self.max_in_flight = address, num_cpus, max_in_flight
        self.retries, self.memory_limit, self.grace = max(0, retries), memory_limit, grace
        self.init_kwargs = dict(init_kwargs or {})
        self.owns_ray = False
        self.instance_refs: dict[str, Any] = {}  # instance key -> ObjectRef, one ray.put per instance
        self.instances_put = 0
        self.pending: dict[Any, tuple[RunTask, float]] = {}
        self._remote = None

    # ---------------------------------------------------------------- session
    def _start(self) -> None:
        ray = self.ray
        if self._remote is not None:
            return
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                      "logging_level": "warning", **self.init_kwargs}
            if self.address:
                _check_reachable(self.address)
                kwargs["address"] = self.address
            else:  # "local": a new instance, even where `ray start` left a cluster ray.init would join
                kwargs["address"] = "local"
                kwargs.setdefault("num_cpus", self.num_cpus or self.max_in_flight or os.cpu_count())
                # runs exchange small objects; Ray's default (30 % of RAM) would be taken from solvers
                kwargs.setdefault("object_store_memory", 256 * 2**20)
            # ray.init installs its own SIGINT/SIGTERM handlers; keep the sweep's (stop cleanly, resume)
            main = threading.current_thread() is threading.main_thread()
            saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)} if main else {}
            saved_path = os.environ.get("PYTHONPATH")
            if kwargs["address"] == "local":  # this machine's workers import what this driver can
                os.environ["PYTHONPATH"] = os.pathsep.join(_driver_paths() + ([saved_path] if saved_path else []))
            try:
                ray.init(**kwargs)
            except (ConnectionError, ValueError, RuntimeError) as e:
                hint = ""
                if self.address and not os.environ.get("RAY_AUTH_MODE"):
                    hint = (" (a cluster with token authentication, the default of `ray start` since Ray 2.59, "
                            "needs RAY_AUTH_MODE=token and its token on the driver too: see docs/ray.md)")
                raise LavpError(f"cannot {'join the Ray cluster at ' + self.address if self.address else 'start Ray'}: "
                                f"{e}{hint}") from None
            finally:
                for s, h in saved.items():
                    signal.signal(s, h)
                if saved_path is None:
                    os.environ.pop("PYTHONPATH", None)
                else:
                    os.environ["PYTHONPATH"] = saved_path
            self.owns_ray = True
        self._remote = ray.remote(run_on_node)
        self._cluster_read = -math.inf

    def _cluster_resources(self) -> dict[str, float]:
        """The cluster's total resources (re-read every 5 s: autoscaling clusters grow and shrink)."""
        self._refresh()
        return self._cluster

    def _node_capacity(self) -> dict[str, float]:
        """The most of each resource one live node has (what a single task can get)."""
        self._refresh()
        return self._largest

    def _refresh(self) -> None:
        if time.monotonic() - self._cluster_read < 5.0:
            return
        self._cluster = self.ray.cluster_resources()
        self._largest = {}
        for node in self.ray.nodes():
            if node.get("Alive", True):
                for k, v in node.get("Resources", {}).items():
                    self._largest[k] = max(self._largest.get(k, 0.0), v)
        self._cluster_read = time.monotonic()

    def _window(self) -> int:
        if self.max_in_flight:
            return self.max_in_flight
        return max(2, int(2 * self._cluster_resources().get("CPU", 1)))

    def task_options(self, name: str) -> dict[str, Any] | str:
        """Ray options for a run of solver ``name``, or why no node of the cluster can run it."""
        res = solver_resources(get_solver_class(name))
        node = self._node_capacity()
        num_cpus = float(res.pop("num_cpus", 1))
        num_gpus = float(res.pop("num_gpus", 0))
        if num_gpus and node.get("GPU", 0) < num_gpus:
            num_gpus = 0.0  # a GPU where there is one, the CPU elsewhere
        if num_cpus > node.get("CPU", 0):
            return (f"{name} declares num_cpus={num_cpus:g}; the largest node of the Ray cluster "
                    f"has {node.get('CPU', 0):g} CPUs")
        missing = [k for k, v in res.items() if node.get(k, 0) < v]
        if missing:
            return f"{name} declares resources {res}; no node of the Ray cluster has enough {', '.join(missing)}"
        opts: dict[str, Any] = {"num_cpus": num_cpus, "num_gpus": num_gpus, "max_retries": self.retries,
                                "retry_exceptions": False}
        if res:
            opts["resources"] = {k: float(v) for k, v in res.items()}
        if self.memory_limit is not None:
            need = int(self.memory_limit * 2**20)
            if need > node.get("memory", 0):
                return (f"memory limit {self.memory_limit:g} MiB exceeds every node's Ray memory resource "
                        f"(largest {node.get('memory', 0) / 2**20:.0f} MiB)")
            opts["memory"] = need
        return opts

    def _instance_ref(self, inst: Instance) -> tuple[str, Any]:
        key = f"{inst.content_hash}/{inst.name}"
        if key not in self.instance_refs:
            self.instance_refs[key] = self.ray.put(inst)
            self.instances_put += 1
        return key, self.instance_refs[key]

    # ---------------------------------------------------------------- Executor
    def run(self, tasks: Sequence[RunTask], time_limit: float | None) -> Iterator[tuple[RunTask, Outcome]]:
        ray = self.ray
        self._start()
        queue = deque(tasks)
        options: dict[str, dict[str, Any] | str] = {}
        refs = {name: solver_ref(name) for name in {t.spec.name for t in tasks}}
        while queue or self.pending:
            while queue and len(self.pending) < self._window():
                task = queue.popleft()
                name = task.spec.name
                if name not in options:
                    options[name] = self.task_options(name)
                opts = options[name]
                if isinstance(opts, str):
                    yield task, Outcome(None, 0.0, "error", f"cannot run on this Ray cluster: {opts}")
                    continue
                key, inst_ref = self._instance_ref(task.instance)
                ref = self._remote.options(**opts).remote(key, [inst_ref], task.spec, task.seed, time_limit,
                                                          refs[name], self.memory_limit, self.retries, self.grace)
                self.pending[ref] = (task, time.perf_counter())
            if not self.pending:
                continue
            waiting = list(self.pending)
            done, rest = ray.wait(waiting, num_returns=1)
            if rest:  # take everything else that is ready too, without waiting
                more, _ = ray.wait(rest, num_returns=len(rest), timeout=0)
                done += more
            for ref in done:
                task, submitted = self.pending.pop(ref)
                yield task, self._outcome(ref, submitted)

    def _outcome(self, ref: Any, submitted: float) -> Outcome:
        try:
            return self.ray.get(ref)
        except self.ray.exceptions.RayError as e:
            kind = type(e).__name__
            first = (str(e).strip().splitlines() or [""])[0][:300]
            if kind in _LOST_ERRORS or isinstance(e, self.ray.exceptions.WorkerCrashedError):
                n = self.retries + 1
                return Outcome(None, time.perf_counter() - submitted, "error",
                               f"Ray task lost ({kind}) after {n} attempt(s): {first}", attempts=n)
            return Outcome(None, time.perf_counter() - submitted, "error", f"Ray task failed ({kind}): {first}")

    def close(self) -> None:
        """Stop what is still queued or running (after Ctrl-C) and shut down the Ray session we started.

        A session this executor started (local, or joined by address) is simply shut down: Ray then
        ends the job's tasks itself. Tasks in a session someone else started are force-cancelled.
        Not ``ray.cancel`` in the first case, nor a gentle cancel in the second: a task finishing
        while it is being cancelled can crash the driver in Ray's task manager
        (``Check failed: it != submissible_tasks_.end()``, ray-project/ray#54846), and a gentle
        cancel makes that race likely, since a cancelled supervisor finishes at once.
        """
        ray = self.ray
        if self.pending and not self.owns_ray:
            for ref in list(self.pending):
                try:
                    ray.cancel(ref, force=True)
                except Exception:  # already finished, or the cluster is gone: nothing left to stop
                    pass
        self.pending.clear()
        self.instance_refs.clear()
        self._remote = None
        if self.owns_ray:
            self.owns_ray = False
            ray.shutdown()
