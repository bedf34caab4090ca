"""Fixtures of the rclpy end-to-end tests: a running `stork node` (its own model directory) and
an rclpy node to talk to it. The whole session must run inside a loopback-only network
namespace (tests/ros/run.sh); this file refuses to start otherwise."""
import os
import pathlib
import signal
import subprocess
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATASET = ROOT / "data/icub_grasp_dataset/iCubGraspDataset"


def only_loopback():
    """True when every network interface is loopback (the namespace rule)."""
    # /proc/net/dev is per network namespace (/sys/class/net may show the host's).
    lines = pathlib.Path("/proc/net/dev").read_text().splitlines()[2:]
    names = [l.split(":")[0].strip() for l in lines]
    return names == ["lo"]


if not only_loopback():
    raise SystemExit("refusing to open DDS outside a loopback-only namespace: use tests/ros/run.sh")

import rclpy  # noqa: E402  (after the namespace check)


def stork_binary():
    return os.environ.get("STORK_BIN", str(ROOT / "target/debug/stork"))


class NodeProcess:
    def __init__(self, model_dir, extra=(), env=None, binary=None, config="config/stork.yaml"):
        self.binary = binary or stork_binary()
        self.config = ROOT / config
        self.model_dir = model_dir
        self.extra = list(extra)
        self.env = dict(env or {})
        self.proc = None
        self.log = model_dir.parent / f"node-{model_dir.name}.log"

    def start(self):
        env = dict(os.environ, RUST_LOG=os.environ.get("RUST_LOG", "info,rustdds=warn,ros2_client=warn"))
        env.update(self.env)
        self.logf = open(self.log, "ab")
        offset = self.log.stat().st_size  # this run's lines only
        self.proc = subprocess.Popen(
            [self.binary, "node", "--config", str(self.config),
             "--model-dir", str(self.model_dir), *self.extra],
            stdout=self.logf, stderr=subprocess.STDOUT, env=env)
        deadline = time.time() + 30
        while time.time() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"stork node exited: {self.log.read_bytes()[offset:][-2000:].decode()}")
            if b"stork node ready" in self.log.read_bytes()[offset:]:
                return self
            time.sleep(0.05)
        raise RuntimeError("stork node did not start in 30 s")

    def stop(self, sig=signal.SIGTERM):
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.logf.close()
        return self.proc.returncode

    def alive(self):
        return self.proc.poll() is None


@pytest.fixture(scope="session")
def ros():
    rclpy.init()
    yield
    rclpy.shutdown()


@pytest.fixture
def model_dir(tmp_path):
    d = tmp_path / "models"
    d.mkdir()
    return d


@pytest.fixture
def stork_node(model_dir):
    n = NodeProcess(model_dir).start()
    yield n
    n.stop()
