"""Speed against a real ROS 2 peer (reported in docs/benchmarks.md, never asserted): latency
from an rclpy head pose to the joint command that reacts to it, and a 640x480 depth stream at
30 Hz received without loss while the control loop keeps its 5 ms deadline."""

import json
import os
import time
from pathlib import Path

import numpy as np

from peer import HEAD, wall_mm

TRIALS = int(os.environ.get("TANDEM_ROS_LATENCY_TRIALS", "40"))


def cpu_model():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def test_head_to_command_latency_and_depth_stream(start):
    duration = 6.0 + TRIALS * 0.25 + 2.0
    tandem, peer = start(camera=True, duration=duration)
    peer.set_depth(wall_mm(3.5))
    a = np.array(HEAD)
    b = a + np.array([0.0, 0.04, 0.0])
    peer.set_head(tuple(a))
    peer.wait_for(lambda: len(peer.trajectories) > 50, 20, "trajectory commands")
    # Count the stream between two quiet moments, so that sent and received compare exactly.
    peer.set_depth(None)
    time.sleep(0.4)
    depth_sent_0 = peer.depth_sent
    inputs_0 = peer.latest_status("tandem: ros inputs")[2]
    runtime_0 = peer.latest_status("tandem: runtime")[2]
    peer.set_depth(wall_mm(3.5))
    time.sleep(3.0)
    latencies = []
    for k in range(TRIALS):
        n0 = len(peer.head_changes)
        peer.set_head(tuple(b if k % 2 == 0 else a))
        peer.wait_for(lambda: len(peer.head_changes) > n0, 2, "the new head pose to go out")
        time.sleep(0.25)
        with peer.lock:
            t_pub = peer.head_changes[n0]
            traj = [(t, np.array(m.points[0].accelerations)) for t, m in peer.trajectories]
        before = [x for t, x in traj if t_pub - 0.1 < t <= t_pub]
        after = [(t, x) for t, x in traj if t > t_pub]
        if len(before) < 3:
            continue
        base = max(np.abs(x1 - x0).max() for x0, x1 in zip(before, before[1:]))
        prev = before[-1]
        for t, x in after:
            if np.abs(x - prev).max() > max(5 * base, 1e-3):
                latencies.append(t - t_pub)
                break
            prev = x
    runtime = peer.latest_status("tandem: runtime")[2]
    peer.set_depth(None)
    time.sleep(0.5)
    depth_sent = peer.depth_sent - depth_sent_0
    inputs = peer.latest_status("tandem: ros inputs")[2]
    received = int(inputs["depth.received"]) - int(inputs_0["depth.received"])
    rejected = int(inputs["depth.rejected"]) - int(inputs_0["depth.rejected"])
    figures, _ = tandem.finish(timeout=duration + 20)
    lat = np.array(latencies) * 1e3
    report = {
        "load_average_1min": os.getloadavg()[0],
        "cpu": cpu_model(),
        "latency_trials": TRIALS,
        "latency_detected": len(latencies),
        "latency_median_ms": float(np.median(lat)) if len(lat) else None,
        "latency_p99_ms": float(np.percentile(lat, 99)) if len(lat) else None,
        "latency_max_ms": float(lat.max()) if len(lat) else None,
        "depth_frames_sent": depth_sent,
        "depth_frames_received": received,
        "depth_frames_rejected": rejected,
        "stream_cycles": int(runtime["cycles"]) - int(runtime_0["cycles"]),
        "stream_deadline_misses": int(runtime["deadline_misses"]) - int(runtime_0["deadline_misses"]),
        "cycles": figures.get("cycles"),
        "deadline_misses": figures.get("deadline_misses"),
        "max_step_us": figures.get("max_step_us"),
        "mean_step_us": figures.get("mean_step_us"),
    }
    out = Path(os.environ.get("TANDEM_ROS_REPORT", Path(__file__).resolve().parents[2] / "target" / "ros2-speed.json"))
    out.write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))
    # Functional checks only (timing is reported, not asserted): reactions were seen, and the
    # fragmented stream got through.
    assert len(latencies) >= TRIALS / 2
    assert received >= 0.9 * depth_sent > 0
