"""`tandem fri --ros-domain`: the FRI link's live status on ROS 2 /diagnostics, read by rclpy
while `tandem fri` drives `tandem krc-sim` over loopback UDP (issue 9: quality, latency, jitter
and misses reported live)."""

import os
import socket
import subprocess

from peer import REPO, Peer

TANDEM = os.environ.get("TANDEM_BIN", str(REPO / "target" / "debug" / "tandem"))


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_fri_link_status_reaches_ros_live(domain):
    listen = f"127.0.0.1:{free_udp_port()}"
    peer = Peer(domain)
    fri = subprocess.Popen(
        [TANDEM, "fri", "--listen", listen, "--duration", "6", "--quiet", "--ros-domain", str(domain)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    krc = None
    try:
        # Before the KRC sends anything: the link waits, an ERROR.
        # (wait_for holds the peer's lock while it asks the predicate)
        link = lambda: any(s.name == "tandem: fri link" for _, arr in peer.diagnostics for s in arr.status)
        peer.wait_for(link, 15, "the link status")
        level, _, values = peer.latest_status("tandem: fri link")
        # (rclpy gives the level, a ROS `byte`, as bytes)
        assert values["phase"] == "Waiting" and level == b"\x02", (level, values)
        krc = subprocess.run(
            [TANDEM, "krc-sim", "--remote", listen, "--cycle-ms", "5", "--cycles", "600", "--quiet"],
            capture_output=True, text=True, timeout=30)
        assert krc.returncode == 0, krc.stderr
        # While the KRC ran, the status showed command mode with the link's figures.
        seen = []
        with peer.lock:
            for _, arr in peer.diagnostics:
                for s in arr.status:
                    if s.name == "tandem: fri link":
                        seen.append((s.level, {kv.key: kv.value for kv in s.values}))
        commanding = [v for _, v in seen if v["phase"] == "Command"]
        assert commanding, [v["phase"] for _, v in seen]
        last = commanding[-1]
        assert last["krc_state"] == "Command"
        assert int(last["accepted"]) > 100 and last["answered"] == last["accepted"]
        assert int(last["lost"]) == 0 and int(last["malformed"]) == 0
        assert abs(float(last["cycle_ms"]) - 5.0) < 1e-3
        assert float(last["latency_mean_us"]) > 0.0 and float(last["jitter_us"]) >= 0.0
        out, err = fri.communicate(timeout=20)
        assert fri.returncode == 0, err
        assert "ros_status_arrays:" in out
    finally:
        if fri.poll() is None:
            fri.kill()
        peer.close()
