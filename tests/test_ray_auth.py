"""Ray's token authentication on a local ``ray.cluster_utils.Cluster``: a driver needs the cluster's token.

Ray >= 2.52 authenticates with a shared token when ``RAY_AUTH_MODE=token`` (the installed Ray's
``Cluster`` takes ``enable_token_auth``). The token here is a file of this test's own
(``RAY_AUTH_TOKEN_PATH``), so ``~/.ray/auth_token`` is neither read nor made.
"""

from __future__ import annotations

import os
import secrets
import subprocess
import sys
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

DRIVER = "import ray; ray.init(address={address!r}); print(int(ray.cluster_resources()['CPU']))"


def _driver(address: str, **env: str) -> subprocess.CompletedProcess[str]:
    """A separate driver process connecting to ``address`` with the given auth variables."""
    clean = {k: v for k, v in os.environ.items() if not k.startswith("RAY_AUTH")}
    code = DRIVER.format(address=address)
    return subprocess.run([sys.executable, "-c", code], env={**clean, **env}, capture_output=True,
                          text=True, timeout=120)  # fmt: skip


@pytest.mark.slow
def test_a_token_cluster_takes_only_drivers_with_its_token(tmp_path: Path, monkeypatch) -> None:
    from ray.cluster_utils import Cluster

    token, wrong = tmp_path / "token", tmp_path / "wrong"
    token.write_text(secrets.token_hex(32))
    wrong.write_text(secrets.token_hex(32))
    monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", str(token))
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1}, enable_token_auth=True)
    try:
        assert os.environ["RAY_AUTH_MODE"] == "token"
        ok = _driver(cluster.address, RAY_AUTH_MODE="token", RAY_AUTH_TOKEN_PATH=str(token))
        assert ok.returncode == 0 and ok.stdout.strip().splitlines()[-1] == "1", ok.stderr[-2000:]
        bad = _driver(cluster.address, RAY_AUTH_MODE="token", RAY_AUTH_TOKEN_PATH=str(wrong))
        assert bad.returncode != 0 and "AuthenticationError" in bad.stderr, bad.stderr[-2000:]
        none = _driver(cluster.address, RAY_AUTH_MODE="disabled")
        assert none.returncode != 0 and "AuthenticationError" in none.stderr, none.stdout
    finally:
        cluster.shutdown()
