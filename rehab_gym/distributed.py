"""Ray as a backend for work beyond one machine (the optional extra ``rehab_gym[ray]``).

:func:`ray_map` runs one function over a list of independent work items as Ray tasks and
returns the results in the order of the items, as :func:`map` would. The function and
its items must be importable and picklable on every worker, so the workers need
``rehab_gym`` installed at the same version (on a cluster: in its image or runtime
environment).

Without an address, a local Ray is started for the call and stopped after it: bound to
127.0.0.1 only, with ``num_cpus`` CPUs, no dashboard and no usage statistics, and a small
object store. With an address (``"ray://host:10001"``, ``"host:6379"`` or ``"auto"``) the
call joins that cluster and leaves it running. A Ray already initialised in this process
is used as it is and left running.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: the local Ray's object store (bytes): results here are small (episode metrics and
#: per-decision series); Ray's own minimum is 75 MiB
LOCAL_OBJECT_STORE_BYTES = 128 * 1024**2


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as e:  # pragma: no cover - depends on the installed extras
        raise RuntimeError("the ray backend needs Ray: pip install 'rehab_gym[ray]'") from e
    return ray


def _init_local(ray: Any, num_cpus: int) -> None:
    """A local Ray on 127.0.0.1 only: no dashboard, no usage statistics.

    On Linux Ray takes the machine's network address as a node's address even when
    asked for 127.0.0.1 (``_node_ip_address`` resolves loopback to it), and its
    processes listen there. Its single-machine mode (``ENABLE_RAY_CLUSTER`` off, as on
    macOS and Windows) takes the loopback address; it is switched on for this start only,
    so a later cluster connection from this process is unaffected."""
    from ray._private import ray_constants

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    cluster = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        ray.init(
            num_cpus=num_cpus,
            include_dashboard=False,
            _node_ip_address="127.0.0.1",
            object_store_memory=LOCAL_OBJECT_STORE_BYTES,
            configure_logging=False,
            log_to_driver=False,
        )
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = cluster


def _apply(fn: Callable[[T], R], item: T) -> R:
    """The task each item becomes (``fn`` travels with it, pickled)."""
    return fn(item)


def ray_map(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    address: str | None = None,
    num_cpus: int = 1,
    task_cpus: int = 1,
    on_result: Callable[[R], Any] | None = None,
) -> list[R]:
    """``[fn(item) for item in items]``, each call a Ray task (``task_cpus`` CPUs each;
    ``num_cpus``: the local Ray's CPUs).

    ``on_result`` is called with each result in the items' order as it is collected (a
    progress bar). A task that raises re-raises here, an instance of its own exception
    type."""
    if num_cpus < 1:
        raise ValueError(f"num_cpus must be at least 1, got {num_cpus}")
    if task_cpus < 1:
        raise ValueError(f"task_cpus must be at least 1, got {task_cpus}")
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        if address is None:
            _init_local(ray, num_cpus)
        else:
            ray.init(address=address, log_to_driver=False)
        started = True
    try:
        task = ray.remote(num_cpus=task_cpus)(_apply)
        refs = [task.remote(fn, item) for item in items]
        out = []
        for ref in refs:
            out.append(ray.get(ref))  # a task's exception re-raises as its own type
            if on_result is not None:
                on_result(out[-1])
        return out
    finally:
        if started:
            ray.shutdown()
