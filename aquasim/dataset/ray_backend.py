"""The Ray backend of `aquasim dataset build`: one Ray task per sequence, across the machines of a cluster.

Each task renders its sequence in aquasim worker processes (a fresh Blender
each, recycled like the local backend's) on the node Ray chose, with the
sequence's own seed from the plan, into the same output root, which must
therefore be one shared file system at the same path on every node. Frame
reports come back through a Ray queue, so the driver shows one progress line
for the whole job, and the driver alone writes the manifest. Ray is optional:
it is imported only here, only when this backend is used.
"""

from __future__ import annotations

import logging
import sys
from dataclasses import asdict
from pathlib import Path

from aquasim.dataset.workers import FrameCallback, SequencePlan, WorkerFailed, render_planned_sequence
from aquasim.errors import AquaSimError
from aquasim.render.settings import RenderSettings

POLL_S = 0.5


def _render_sequence_task(plan: dict, settings: dict, root: str, frames_per_worker: int, events) -> tuple[int, str]:
    """Runs on a Ray worker: the same render_planned_sequence as the local backend, reporting into events.

    Returns the number of worker processes it started and the id of the node it ran on.
    """
    import ray

    started = render_planned_sequence(
        SequencePlan(**plan),
        RenderSettings(**settings),
        Path(root),
        frames_per_worker,
        lambda seq_id, n, skipped: events.put((seq_id, n, skipped)),
    )
    return started, ray.get_runtime_context().get_node_id()


def ray_backend(address: str | None = None, workers: int = 2, cpus_per_task: float = 1.0, node_ip: str | None = None):
    """A backend for build_dataset: connect to the cluster at address, or start a local one with `workers` CPUs.

    node_ip is this machine's address in the cluster (ray start's --node-ip-address); a
    local cluster listens on 127.0.0.1 unless told otherwise.
    """
    if workers < 1:
        raise AquaSimError(f"--workers {workers}: must be at least 1")
    if cpus_per_task <= 0:
        raise AquaSimError(f"--cpus-per-task {cpus_per_task}: must be more than 0")

    def render(
        plans: list[SequencePlan],
        settings: RenderSettings,
        root: Path,
        frames_per_worker: int,
        on_frames: FrameCallback,
    ) -> int:
        return render_with_ray(
            plans, settings, root, frames_per_worker, on_frames, address, workers, cpus_per_task, node_ip
        )

    return render


def render_with_ray(
    plans: list[SequencePlan],
    settings: RenderSettings,
    root: Path,
    frames_per_worker: int,
    on_frames: FrameCallback,
    address: str | None,
    workers: int,
    cpus_per_task: float,
    node_ip: str | None,
) -> int:
    try:
        import ray
        from ray.util.queue import Queue
    except ImportError:
        raise AquaSimError("--backend ray: Ray is not installed; `pip install ray`, or use --backend local") from None
    try:
        if address:
            ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False, _node_ip_address=node_ip)
        else:
            ray.init(
                address="local",
                num_cpus=workers,
                include_dashboard=False,
                logging_level=logging.WARNING,
                log_to_driver=False,
                _node_ip_address=node_ip or "127.0.0.1",
            )  # a new one, even beside another
    except (ConnectionError, ValueError, RuntimeError) as exc:
        where = f"--ray-address {address}" if address else "--backend ray"
        raise AquaSimError(f"{where}: cannot start or reach Ray ({str(exc).splitlines()[0]})") from None
    try:
        events = Queue(actor_options={"num_cpus": 0})
        task = ray.remote(num_cpus=cpus_per_task, max_retries=2)(_render_sequence_task)
        owner = {
            task.remote(asdict(p), asdict(settings), str(Path(root).resolve()), frames_per_worker, events): p
            for p in plans
        }
        pending, started, nodes = list(owner), 0, set()
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1, timeout=POLL_S)
                _pass_on(events, on_frames)
                for ref in ready:
                    workers_started, node = _result(ray, ref, owner[ref])
                    started += workers_started
                    nodes.add(node)
            _pass_on(events, on_frames)
        except BaseException:
            for ref in pending:  # a failure or Ctrl-C here stops the cluster's work too
                ray.cancel(ref, force=True)
            raise
        print(f"ray: {len(plans)} sequences ran on {len(nodes)} nodes", file=sys.stderr)
        return started
    finally:
        ray.shutdown()


def _pass_on(events, on_frames: FrameCallback) -> None:
    for seq_id, n, skipped in events.get_nowait_batch(events.qsize()):
        on_frames(seq_id, n, skipped)


def _result(ray, ref, plan: SequencePlan) -> tuple[int, str]:
    """The task's result, or its failure as a one-line error."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        if isinstance(exc.cause, WorkerFailed):
            raise WorkerFailed(str(exc.cause)) from None
        raise AquaSimError(f"{plan.seq_id}: Ray task failed: {str(exc.cause or exc).splitlines()[0]}") from None
    except ray.exceptions.RayError as exc:  # the worker or its node died and the retries ran out
        raise AquaSimError(f"{plan.seq_id}: Ray could not run the task: {str(exc).splitlines()[0]}") from None
