"""Tandem's `tandem ros` against ROS 2 Jazzy's own rclpy (Fast DDS): both directions of every
topic, the staleness rules on silent publishers, and bad messages rejected while the node keeps
running. docs/ros2.md describes the topics."""

import math
import os
import subprocess
import time
import tomllib

import numpy as np

from peer import CAMERA_POS, CX, CY, FX, HEAD, JOINTS, LOOK_AT, REPO, camera_rotation, wall_mm

CONTROLLER, INPUTS, RUNTIME = "tandem: controller", "tandem: ros inputs", "tandem: runtime"


def values(peer, name):
    status = peer.latest_status(name)
    assert status is not None, f"no diagnostics status {name}"
    return status[2]


def vec(text):
    return np.array([float(x) for x in text.split(",")])


def wait_status(peer, predicate, timeout, what):
    def check():
        for _, arr in reversed(peer.diagnostics[-1:]):
            s = {st.name: {kv.key: kv.value for kv in st.values} for st in arr.status}
            return CONTROLLER in s and predicate(s[CONTROLLER])
        return False

    peer.wait_for(check, timeout, what)


def stamp_s(header):
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def controller_history(peer):
    """(stamp, values) of the controller status of every diagnostics message received, in
    order: the stamp is the controller cycle's (ROS time)."""
    with peer.lock:
        arrays = [m for _, m in peer.diagnostics]
    return [
        (stamp_s(arr.header), {kv.key: kv.value for kv in st.values})
        for arr in arrays
        for st in arr.status
        if st.name == CONTROLLER
    ]


def control_points():
    """The control points of the robot description the node runs (lwr4), in order."""
    with open(REPO / "crates" / "model" / "robots" / "lwr4" / "lwr4.toml", "rb") as f:
        return tomllib.load(f)["control_point"]


def control_point_radius(name):
    """A control point's radius in the robot description the node runs (lwr4)."""
    return next(p["radius"] for p in control_points() if p["name"] == name)


# The number of control points and the tool tip's index among them (the paper's nine, the tool
# tip last of those, then the hand: docs/equations.md C13).
N_POINTS = len(control_points())
TIP = next(k for k, p in enumerate(control_points()) if p["name"] == "tool_tip")


def test_commands_come_back_and_follow_the_head(start):
    tandem, peer = start(camera=True)
    peer.set_depth(wall_mm(3.5))
    peer.set_head(HEAD)
    peer.wait_for(lambda: len(peer.commands) > 20, 20, "joint commands")
    wait_status(peer, lambda c: c["head_status"] == "tracking", 5, "tracking")
    # The arm's error when tracking began (the first such status): |target − ee| of that cycle,
    # a quarter metre from the start posture Q0 to the follow target.
    c0 = next(c for _, c in controller_history(peer) if c["head_status"] == "tracking")
    start_error = float(c0["position_error_norm"])
    assert abs(start_error - np.linalg.norm(vec(c0["target"]) - vec(c0["ee_position"]))) < 1e-9, c0
    assert start_error > 0.2, c0
    # Move the head sideways: the target follows it, and the end-effector follows the target.
    moved = (HEAD[0], HEAD[1] + 0.15, HEAD[2])
    target_0 = vec(values(peer, CONTROLLER)["target"])
    peer.set_head(moved, (LOOK_AT[0], LOOK_AT[1] + 0.15, LOOK_AT[2]))
    time.sleep(0.5)
    target_1 = vec(values(peer, CONTROLLER)["target"])
    assert target_1[1] - target_0[1] > 0.1, (target_0, target_1)
    ee_0 = vec(values(peer, CONTROLLER)["ee_position"])
    time.sleep(3.0)
    c = values(peer, CONTROLLER)
    ee_1, target = vec(c["ee_position"]), vec(c["target"])
    assert np.linalg.norm(target - ee_1) < np.linalg.norm(target - ee_0) - 0.03
    assert c["mode"] == "follow" and c["status"] == "0", c
    # The arm has closed most of its error, although the target moved 15 cm meanwhile.
    assert float(c["position_error_norm"]) < start_error - 0.15, (start_error, c["position_error_norm"])
    # Both command forms carry the same joint positions, in the configured joint names.
    with peer.lock:
        t_cmd, data = peer.commands[-1]
        _, traj = peer.trajectories[-1]
    assert list(traj.joint_names) == JOINTS
    p = traj.points[0]
    assert len(p.positions) == len(p.velocities) == len(p.accelerations) == 7
    assert p.time_from_start.nanosec == 5_000_000 and p.time_from_start.sec == 0
    assert np.abs(np.array(p.positions) - np.array(data)).max() < 0.01
    # The joint command's q is what the diagnostics report (the robot reaches each command).
    assert np.abs(vec(c["q"]) - np.array(data)).max() < 0.05
    assert tandem.alive()


def test_every_published_topic(start):
    tandem, peer = start(camera=True)
    peer.set_head(HEAD)
    peer.wait_for(lambda: len(peer.commands) > 20, 20, "joint commands")
    # Without depth: monitored stop, clearances unknown (NaN).
    wait_status(peer, lambda c: int(c["status"]) & 4, 5, "depth_stale")
    with peer.lock:
        _, clear = peer.clearances[-1]
    assert len(clear.data) == N_POINTS and all(math.isnan(x) for x in clear.data)
    assert clear.layout.dim[0].label == "control_points" and clear.layout.dim[0].size == N_POINTS
    # A wall far behind: fresh depth, nothing within rho (inf clearances).
    peer.set_depth(wall_mm(3.8))
    wait_status(peer, lambda c: c["status"] == "0", 5, "fresh depth")
    time.sleep(0.2)
    with peer.lock:
        _, clear = peer.clearances[-1]
    assert all(math.isinf(x) for x in clear.data), list(clear.data)
    # An obstacle patch 12 cm behind the end-effector as the camera sees it (behind, so that the
    # tool is not in the patch's shadow, which depth space counts as occupied): the tool tip's
    # clearance drops below rho, to what the patch's own geometry gives (minus the point's
    # radius), and its risk rises.
    c = values(peer, CONTROLLER)
    ee = vec(c["ee_position"])
    r = camera_rotation()
    p_cam = r.T @ (ee - np.array(CAMERA_POS))
    u, v = FX * p_cam[0] / p_cam[2] + CX, FX * p_cam[1] / p_cam[2] + CY
    depth = wall_mm(3.8)
    z = p_cam[2] + 0.12
    half = 12
    depth[int(v) - half : int(v) + half, int(u) - half : int(u) + half] = int(z * 1000)
    peer.set_depth(depth)
    time.sleep(0.5)
    with peer.lock:
        _, clear = peer.clearances[-1]
        _, target = peer.targets[-1]
        all_markers = [m for _, m in peer.markers[-20:]]
        diags = {stamp_s(m.header): m for _, m in peer.diagnostics[-20:]}
    # The markers and the diagnostics of one cycle carry its stamp: the newest such pair.
    markers, diag = next(
        (m, diags[stamp_s(m.markers[0].header)]) for m in reversed(all_markers) if stamp_s(m.markers[0].header) in diags
    )
    c = {kv.key: kv.value for kv in diag.status[0].values}
    ns = {}
    for m in markers.markers:
        ns.setdefault(m.ns, []).append(m)
    # The patch's points in W, as the engine sees them (pixel grid, millimetres).
    vs, us = np.mgrid[int(v) - half : int(v) + half, int(u) - half : int(u) + half]
    zs = np.full(us.shape, int(z * 1000) / 1000.0)
    pts = np.stack([(us - CX) * zs / FX, (vs - CY) * zs / FX, zs], axis=-1).reshape(-1, 3)
    world = pts @ r.T + np.array(CAMERA_POS)
    # The tool tip (control point TIP, from the markers of the same cycle) and its nearest
    # obstacle point (its segment in `nearest`): the nearest point is a point of the patch, the
    # closest one, and clearance = distance − the tool tip's radius (lwr4.toml: 2 cm). The
    # engine measures to these very points (pixel centres at the frame's millimetre depths,
    # held as f32 metres): they differ by f32 rounding only, ~1e-7 m at these distances.
    tip_p = ns["control_points"][0].points[TIP]
    tip_p = np.array([tip_p.x, tip_p.y, tip_p.z])
    segs = ns["nearest"][0].points
    pairs = [(np.array([a.x, a.y, a.z]), np.array([b.x, b.y, b.z])) for a, b in zip(segs[::2], segs[1::2])]
    nearest = [b for a, b in pairs if np.linalg.norm(a - tip_p) < 1e-9]
    assert nearest, "no nearest point for the tool tip"
    nearest = nearest[0]
    assert np.linalg.norm(world - nearest, axis=1).min() < 1e-5
    geometric = np.linalg.norm(world - tip_p, axis=1).min()
    assert abs(np.linalg.norm(nearest - tip_p) - geometric) < 1e-5
    tip = float(c["d_min.tool_tip"])
    assert tip < 0.3, c
    radius = control_point_radius("tool_tip")
    assert radius == 0.02
    assert abs(tip - (geometric - radius)) < 1e-5, (tip, geometric, radius)
    assert float(c["risk.tool_tip"]) > 0
    assert math.isfinite(clear.data[TIP]) and clear.data[TIP] < 0.3
    # Target: in the world frame, stamped with ROS time, the controller's target.
    assert target.header.frame_id == "world"
    assert abs(target.header.stamp.sec - time.time()) < 5
    t = vec(values(peer, CONTROLLER)["target"])
    assert np.linalg.norm(np.array([target.point.x, target.point.y, target.point.z]) - t) < 0.05
    # Markers: cleared, robot capsules, control points coloured by risk, nearest segments,
    # target.
    assert markers.markers[0].action == 3
    assert {"robot", "control_points", "nearest", "target"} <= set(ns), set(ns)
    cps = ns["control_points"][0]
    assert len(cps.points) == N_POINTS and len(cps.colors) == N_POINTS
    assert cps.colors[TIP].r > 0 and cps.colors[TIP].g < 1
    assert len(ns["nearest"][0].points) >= 2
    assert all(m.header.frame_id == "world" for m in markers.markers)
    # Diagnostics: the three statuses, a level, the runtime's figures.
    names = [s.name for s in diag.status]
    assert names[:3] == [CONTROLLER, INPUTS, RUNTIME]
    rt = values(peer, RUNTIME)
    assert int(rt["cycles"]) > 100 and "deadline_misses" in rt
    assert tandem.alive()


def test_silent_publishers_hold_then_stop(start):
    tandem, peer = start(camera=True)
    peer.set_depth(wall_mm(3.5))
    peer.set_head(HEAD)
    peer.wait_for(lambda: len(peer.commands) > 20, 20, "joint commands")
    wait_status(peer, lambda c: c["head_status"] == "tracking" and c["status"] == "0", 5, "tracking")
    time.sleep(0.5)
    # The head tracker falls silent: hold (last target kept), then stop after the grace period.
    peer.set_head(None)
    wait_status(peer, lambda c: c["head_status"] == "holding", 1.0, "head holding")
    c = values(peer, CONTROLLER)
    assert c["mode"] == "follow" and c["requested_mode"] == "follow"
    wait_status(peer, lambda c: c["head_status"] == "lost" and c["mode"] == "stop", 3.0, "head lost")
    # When, on the controller's clock (the diagnostics' stamps, 20 Hz), measured from the
    # stamp of the last head pose published: holding once it is older than head_max_age
    # (0.1 s), lost head_grace (1 s) later. A transition shows in the next diagnostics: within
    # two publish periods (0.1 s; one, plus slack for a late publication); it may come up to
    # 20 ms early if the last two poses were lost (best-effort).
    with peer.lock:
        t_last = peer.head_last_stamp
    history = [(t - t_last, c) for t, c in controller_history(peer) if t > t_last]
    first_hold = next(dt for dt, c in history if c["head_status"] == "holding")
    last_tracking = max((dt for dt, c in history if c["head_status"] == "tracking"), default=0.0)
    first_lost = next(dt for dt, c in history if c["head_status"] == "lost")
    last_holding = max(dt for dt, c in history if c["head_status"] == "holding")
    assert last_tracking <= 0.1 + 1e-3 and 0.1 - 0.02 < first_hold <= 0.1 + 0.1, (last_tracking, first_hold)
    assert last_holding <= 1.1 + 1e-3 and 1.1 - 0.02 < first_lost <= 1.1 + 0.1, (last_holding, first_lost)
    assert all(c["mode"] == "follow" for dt, c in history if dt < first_lost)
    assert next(c for dt, c in history if dt == first_lost)["mode"] == "stop"
    c = values(peer, CONTROLLER)
    assert c["requested_mode"] == "follow" and "head_lost" in peer.latest_status(CONTROLLER)[1]
    # The head comes back: tracking and follow resume.
    peer.set_head(HEAD)
    wait_status(peer, lambda c: c["head_status"] == "tracking" and c["mode"] == "follow", 2, "re-acquired")
    # The camera falls silent: monitored stop, the joints come to rest.
    peer.set_depth(None)
    wait_status(peer, lambda c: int(c["status"]) & 4, 1.0, "depth_stale")
    time.sleep(2.0)
    with peer.lock:
        _, traj = peer.trajectories[-1]
    assert np.abs(np.array(traj.points[0].velocities)).max() < 1e-3, list(traj.points[0].velocities)
    # The robot falls silent: no fresh joint state; the port brakes to rest from its last
    # command (≤ 0.1 s to notice, ≤ V/A ≈ 0.7 s to stop), then sends nothing.
    peer.set_depth(wall_mm(3.5))
    with peer.lock:
        peer.joints_silent = True
    time.sleep(1.0)
    n = len(peer.commands)
    time.sleep(0.5)
    assert len(peer.commands) == n
    with peer.lock:
        peer.joints_silent = False
    peer.wait_for(lambda: len(peer.commands) > n + 20, 3, "commands to resume")
    assert tandem.alive()


def test_two_cameras_are_fresh_only_together(start):
    tandem, peer = start(camera=True, cameras=2)
    peer.set_head(HEAD)
    peer.set_depth(wall_mm(3.5))
    peer.wait_for(lambda: len(peer.commands) > 20, 20, "joint commands")
    # One camera of two: the set is incomplete, depth stays stale (monitored stop).
    time.sleep(0.5)
    assert int(values(peer, CONTROLLER)["status"]) & 4
    # Both (the second in 32FC1): fresh.
    with peer.lock:
        peer.depth2_mm = wall_mm(3.6)
    wait_status(peer, lambda c: c["status"] == "0", 3, "fresh depth from both cameras")
    # The second falls silent: the set's stamp is its oldest frame's, so depth goes stale.
    with peer.lock:
        peer.depth2_mm = None
    wait_status(peer, lambda c: int(c["status"]) & 4, 1.0, "depth_stale")
    assert tandem.alive()


def rejected(peer, key):
    return int(values(peer, INPUTS)[f"{key}.rejected"])


def test_bad_messages_are_rejected_and_the_node_survives(start):
    tandem, peer = start(camera=True)
    peer.set_depth(wall_mm(3.5))
    peer.set_head(HEAD)
    peer.wait_for(lambda: len(peer.commands) > 20, 20, "joint commands")
    wait_status(peer, lambda c: c["head_status"] == "tracking" and c["status"] == "0", 5, "tracking")
    # (A frame that arrives before the first joint state cannot be cleaned of the robot and is
    # rejected: count from here.)
    keys = ("head", "joint_states", "depth", "camera_info", "mode", "theta_d")
    base = {k: rejected(peer, k) for k in keys}
    rot = np.eye(3)
    bad_heads = []
    m = peer.head_msg(HEAD, rot)
    m.pose.position.x = float("nan")
    bad_heads.append(m)
    m = peer.head_msg(HEAD, rot)
    m.pose.orientation.w = 3.0
    bad_heads.append(m)
    m = peer.head_msg(HEAD, rot)
    m.header.frame_id = "map"
    bad_heads.append(m)
    for m in bad_heads:
        peer.head_pub.publish(m)
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, String

    js = JointState()
    js.header.stamp = peer.head_msg(HEAD, rot).header.stamp
    js.name = JOINTS[:6] + ["elbow_of_someone_else"]
    js.position = [0.0] * 7
    peer.joint_pub.publish(js)
    js2 = JointState()
    js2.header.stamp = js.header.stamp
    js2.name = list(JOINTS)
    js2.position = [0.0] * 6
    peer.joint_pub.publish(js2)
    rgb = peer.image_msg(wall_mm(3.5))
    rgb.encoding = "rgb8"
    peer.image_pub.publish(rgb)
    short = peer.image_msg(wall_mm(3.5))
    short.data = short.data[:-2]
    peer.image_pub.publish(short)
    small = peer.image_msg(wall_mm(3.5)[:240, :320])
    peer.image_pub.publish(small)
    peer.info_pub.publish(peer.camera_info(fx=600.0))
    peer.mode_pub.publish(String(data="dance"))
    peer.theta_pub.publish(Float64(data=float("nan")))
    peer.theta_pub.publish(Float64(data=400.0))

    def all_counted():
        expected = {"head": 3, "joint_states": 2, "depth": 3, "camera_info": 1, "mode": 1, "theta_d": 2}
        return all(rejected(peer, k) - base[k] >= n for k, n in expected.items())

    end = time.time() + 5
    while time.time() < end and not all_counted():
        time.sleep(0.05)
    v = values(peer, INPUTS)
    assert all_counted(), v
    assert peer.latest_status(INPUTS)[0] == b"\x01"
    assert v["last_rejection"]
    # Still running, tracking, and valid commands: a good mode and theta_d are applied.
    assert tandem.alive()
    peer.theta_pub.publish(Float64(data=30.0))
    peer.mode_pub.publish(String(data="circle"))
    wait_status(
        peer,
        lambda c: c["requested_mode"] == "circle" and abs(math.degrees(float(c["theta_d"])) - 30.0) < 1e-6,
        3,
        "circle mode with theta_d 30",
    )
    n = len(peer.commands)
    time.sleep(0.3)
    assert len(peer.commands) > n + 30
    with peer.lock:
        assert all(math.isfinite(x) for x in peer.commands[-1][1])
    wait_status(peer, lambda c: c["head_status"] == "tracking", 2, "still tracking")
    assert tandem.alive()


def test_a_bad_configuration_is_a_clear_error(tmp_path):
    binary = os.environ.get("TANDEM_BIN", str(REPO / "target" / "debug" / "tandem"))
    for text, needle in [
        ("[robot]\nmodle = 'lwr4'\n", "modle"),
        ("[node]\ndomain_id = 999\n", "domain_id"),
        ("[[camera]]\nfile = 'nope.toml'\nimage_topic = '/d'\n", "nope.toml"),
    ]:
        path = tmp_path / "bad.toml"
        path.write_text(text)
        r = subprocess.run([binary, "ros", "--config", str(path)], capture_output=True, text=True, timeout=20)
        assert r.returncode == 1 and needle in r.stderr, (text, r.returncode, r.stderr)
