"""The Ray backend on a real local cluster (a head and two worker nodes): the same bytes as the serial build."""

from __future__ import annotations

import pytest

from aquasim.dataset.validate import validate_dataset
from tests.aquasim.dataset_helpers import aquasim, dataset_files, manifest_without_command

pytest.importorskip("ray", reason="Ray is not installed (pip install ray); the ray backend cannot be tested")
from ray.cluster_utils import Cluster  # noqa: E402  (only once Ray is known to be there)

pytestmark = pytest.mark.render

# Every node and the driver on a loopback address: nothing of the test cluster is reachable from outside.
# 127.0.0.2, not 127.0.0.1: Ray rewrites 127.0.0.1 in an address to the machine's network address.
LOOPBACK = "127.0.0.2"


@pytest.fixture(scope="module")
def ray_cluster():
    cluster = Cluster(
        initialize_head=True, head_node_args={"num_cpus": 0, "include_dashboard": False, "node_ip_address": LOOPBACK}
    )
    for _ in range(2):  # two worker nodes of one CPU each: the two tasks run on different raylets
        cluster.add_node(num_cpus=1, node_ip_address=LOOPBACK)
    cluster.wait_for_nodes()
    yield cluster.address
    cluster.shutdown()


@pytest.mark.slow  # a head and two worker nodes, three sequences through them: 31 s (2-core Intel Xeon, 2026-12-22)
def test_ray_cluster_with_two_workers_renders_the_serial_bytes(tiny_dataset, ray_cluster, tmp_path):
    config, reference, _ = tiny_dataset
    root = tmp_path / "ray"
    result = aquasim(
        "dataset",
        "build",
        "--config",
        config,
        "--out",
        root,
        "--backend",
        "ray",
        "--ray-address",
        ray_cluster,
        "--ray-node-ip",
        LOOPBACK,
    )
    assert "sequences 3/3" in result.stderr and "frames 6/6" in result.stderr  # progress came back through Ray
    assert "3 worker processes" in result.stdout
    assert "ray: 3 sequences ran on 2 nodes" in result.stderr
    assert dataset_files(root) == dataset_files(reference)
    assert manifest_without_command(root) == manifest_without_command(reference)
    assert validate_dataset(root).ok


def test_an_unreachable_cluster_is_a_one_line_error(tmp_path, tiny_dataset):
    result = aquasim(
        "dataset",
        "build",
        "--config",
        tiny_dataset[0],
        "--out",
        tmp_path / "out",
        "--backend",
        "ray",
        "--ray-address",
        "not-an-address",
        check=False,
    )
    assert result.returncode == 2 and "--ray-address not-an-address" in result.stderr.strip().splitlines()[-1]


@pytest.mark.slow  # a local Ray runtime starts and stops: 16 s (2-core Intel Xeon, 2026-12-22)
def test_without_an_address_ray_starts_a_local_cluster(tiny_dataset, tmp_path):
    config, reference, _ = tiny_dataset
    root = tmp_path / "local"
    result = aquasim(
        "dataset", "build", "--config", config, "--out", root, "--backend", "ray", "--workers", "2", "--shard", "1/3"
    )
    assert "ray: 1 sequences ran on 1 nodes" in result.stderr
    rendered = {k: v for k, v in dataset_files(root).items() if k.startswith("harbor/")}
    assert rendered and rendered == {
        k: v for k, v in dataset_files(reference).items() if k.startswith("harbor/seq_0001/")
    }
