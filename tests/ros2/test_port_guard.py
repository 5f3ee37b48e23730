"""The bound guarantee at the ROS 2 robot port (docs/controller.md "The guard at the port",
docs/ros2.md "The robot port"), against robot drivers that misbehave the way real ones do.

Each case is a real rclpy peer playing a position-controlled arm that publishes positions
only (no velocities), stamped from its own clock, from an rclpy timer — at 200, 100 or 50 Hz
(ros2_control's joint_state_broadcaster commonly runs at 50–100 Hz under a 200 Hz loop), in
bursts of two samples with equal or 10 µs-apart stamps, as a lagging arm (a first-order 20 ms
lag on the commands), or falling silent for 0.5 s and resuming — and a fixed head pose at
100 Hz. The peer checks *every* command it receives against the bounds of the robot
description (read from the URDF here, independently of Tandem): position, velocity
`|Δq| ≤ V·T` and acceleration `|Δ²q| ≤ A·T²`. Each peer runs in a process of its own (one
Python interpreter cannot take 7 × 500 callbacks a second: it would drop commands, and a
dropped command looks like a bound violation), against one `tandem ros` each, `WAVE` cases at
a time; the peer must have received exactly the commands Tandem's last status counts, or the
check would not be a check.
"""

import math
import multiprocessing
import threading
import time
import xml.etree.ElementTree as ET

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy, qos_profile_sensor_data

from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from diagnostic_msgs.msg import DiagnosticArray

from peer import HEAD, JOINTS, LOOK_AT, Q0, REPO, Tandem, look_rotation, quaternion_xyzw, stamp, write_config

PERIOD = 0.005  # the controller's default period
DURATION = 60.0
WAVE = 4  # cases at a time (2 cores: 4 × (tandem + peer) keeps every peer lossless)
DEPTH = 1000  # keep-last depth of Tandem's topics and of the peer's command subscription
ACCELERATION = math.radians(300.0)  # crates/model/robots/lwr4/lwr4.toml: "*" = 300 deg/s^2


def urdf_limits():
    """(lower, upper, velocity) per joint, from the LWR4's URDF, in model order."""
    root = ET.parse(REPO / "crates/model/robots/lwr4/lwr4.urdf").getroot()
    out = []
    for j in root.iter("joint"):
        if j.get("type") in ("revolute", "prismatic"):
            lim = j.find("limit")
            out.append((float(lim.get("lower")), float(lim.get("upper")), float(lim.get("velocity"))))
    assert len(out) == 7, out
    return out


class Arm:
    """A misbehaving position-controlled arm driver and a checker of every command."""

    def __init__(self, domain, name, rate=200.0, burst=None, lag=0.0, gap=None):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.lock = threading.Lock()
        self.burst, self.lag, self.gap = burst, lag, gap
        self.q = list(Q0)  # the arm's position
        self.target = list(Q0)  # the last command
        self.last_t = time.time()
        self.started = time.time()
        self.limits = urdf_limits()
        self.commands = 0
        self.violations = []  # (kind, joint, value, bound)
        self.prev = None  # the previous two commands
        self.prev2 = None
        self.statuses = {}
        reliable = QoSProfile(depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        self.joint_pub = self.node.create_publisher(JointState, "/joint_states", qos_profile_sensor_data)
        self.head_pub = self.node.create_publisher(PoseStamped, "/tandem/head_pose", qos_profile_sensor_data)
        self.node.create_subscription(Float64MultiArray, "/forward_position_controller/commands", self.on_command, reliable)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, reliable)
        self.node.create_timer(1.0 / rate, self.publish_joints)
        self.node.create_timer(0.01, self.publish_head)
        self.rotation = look_rotation(HEAD, LOOK_AT)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def on_command(self, msg):
        x = list(msg.data)
        with self.lock:
            self.commands += 1
            for j, (lo, hi, v) in enumerate(self.limits):
                if not (lo - 1e-9 <= x[j] <= hi + 1e-9):
                    self.violations.append(("position", j, x[j], (lo, hi)))
                if self.prev is not None:
                    step = x[j] - self.prev[j]
                    if abs(step) > v * PERIOD * (1 + 1e-6) + 1e-12:
                        self.violations.append(("velocity", j, step / PERIOD, v))
                    if self.prev2 is not None:
                        second = step - (self.prev[j] - self.prev2[j])
                        if abs(second) > ACCELERATION * PERIOD**2 * (1 + 1e-6) + 1e-12:
                            self.violations.append(("acceleration", j, second / PERIOD**2, ACCELERATION))
            self.prev2, self.prev = self.prev, x
            self.target = x

    def on_diagnostics(self, msg):
        with self.lock:
            for s in msg.status:
                self.statuses[s.name] = {kv.key: kv.value for kv in s.values}

    def advance(self, now):
        """The arm moves toward its last command (at once, or with a first-order lag)."""
        dt = max(0.0, now - self.last_t)
        self.last_t = now
        if self.lag <= 0.0:
            self.q = list(self.target)
        else:
            a = 1.0 - math.exp(-dt / self.lag)
            self.q = [q + a * (t - q) for q, t in zip(self.q, self.target)]

    def state(self, t):
        m = JointState()
        m.header.stamp = stamp(t)
        m.name = list(JOINTS)
        m.position = [float(v) for v in self.q]
        return m

    def publish_joints(self):
        now = time.time()
        if self.gap is not None and self.gap[0] <= now - self.started < self.gap[1]:
            return
        with self.lock:
            self.advance(now)
            first = self.state(now)
        self.joint_pub.publish(first)
        if self.burst is not None:
            # A second sample at once: the same stamp, or 10 µs later.
            with self.lock:
                self.advance(time.time())
                second = self.state(now + self.burst)
            self.joint_pub.publish(second)

    def publish_head(self):
        m = PoseStamped()
        m.header.stamp = stamp(time.time())
        m.header.frame_id = "world"
        m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, HEAD)
        x, y, z, w = quaternion_xyzw(self.rotation)
        m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = x, y, z, w
        self.head_pub.publish(m)

    def close(self):
        self.executor.shutdown()
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self.context.try_shutdown()


CASES = {
    "positions_200hz": dict(rate=200.0),
    "positions_100hz": dict(rate=100.0),
    "positions_50hz": dict(rate=50.0),
    "burst_equal_stamps": dict(rate=100.0, burst=0.0),
    "burst_10us": dict(rate=100.0, burst=1e-5),
    "lagging_arm_20ms": dict(rate=200.0, lag=0.02),
    "silent_0_5s": dict(rate=200.0, gap=(20.0, 20.5)),
}


def run_arm(domain, name, args, stop, results):
    """One peer in its own process until `stop` is set; its outcome into `results`."""
    arm = Arm(domain, name, **args)
    try:
        stop.wait(DURATION + 120)
        # Drain: on a loaded machine this interpreter can lag behind the reliable stream; take
        # what is still in flight until nothing new arrives for half a second (at most 20 s).
        settle = time.time() + 20.0
        while time.time() < settle:
            with arm.lock:
                seen = arm.commands
            time.sleep(0.5)
            with arm.lock:
                if arm.commands == seen:
                    break
    finally:
        with arm.lock:
            outcome = dict(
                commands=arm.commands,
                first=list(arm.violations[:5]),
                violations=len(arm.violations),
                port=dict(arm.statuses.get("tandem: robot port", {})),
                controller=dict(arm.statuses.get("tandem: controller", {})),
            )
        arm.close()
        results.put((name, outcome))


def test_no_command_leaves_the_bounds_whatever_the_driver_does(tmp_path):
    spawn = multiprocessing.get_context("spawn")
    outcome, errors = {}, {}
    cases = list(CASES.items())
    for start in range(0, len(cases), WAVE):
        wave = []
        results, stop = spawn.Queue(), spawn.Event()
        for k, (name, args) in enumerate(cases[start : start + WAVE], start):
            directory = tmp_path / name
            directory.mkdir()
            domain = 60 + k
            config = write_config(directory, domain, camera=False, extra=f"[qos]\ndepth = {DEPTH}\n")
            arm = spawn.Process(target=run_arm, args=(domain, name, args, stop, results))
            arm.start()
            wave.append((name, arm, Tandem(config, DURATION)))
        try:
            for name, _, tandem in wave:
                _, errors[name] = tandem.finish(timeout=DURATION + 60)
            time.sleep(1.0)  # the last commands and status in flight
            stop.set()
            for _ in wave:
                name, o = results.get(timeout=30)
                outcome[name] = o
        finally:
            stop.set()
            for _, arm, tandem in wave:
                tandem.kill()
                arm.join(timeout=10)
                if arm.is_alive():
                    arm.kill()
    report = "\n".join(f"{n}: {o['commands']} commands, {o['violations']} violations {o['first']}, port {o['port']}" for n, o in outcome.items())
    print(report)
    assert set(outcome) == set(CASES), report
    for name, o in outcome.items():
        port, controller, err = o["port"], o["controller"], errors[name]
        assert port, f"{name}: no 'tandem: robot port' status\n{err[-2000:]}"
        # A minute at 200 Hz (the silent case brakes and holds for its 0.5 s), and the peer
        # received exactly the commands Tandem's last status counts: the node publishes every
        # command its loop counted, then that status, as it stops (docs/ros2.md, "The robot port").
        assert o["commands"] > 0.5 * DURATION / PERIOD, f"{name}: only {o['commands']} commands\n{err[-2000:]}"
        assert o["commands"] == int(port["commands"]), f"{name}: the peer received {o['commands']} commands, the last status counts {port}"
        assert o["violations"] == 0, f"{name}: {o['violations']} bound violations, first {o['first']}"
        assert port["commands_dropped"] == "0", f"{name}: {port}"
        # A tracking fault (commands delivered late on this loaded machine) stops and resumes
        # from the held command: allowed, and covered by the bound check above.
        assert port["guard_interventions"] == "0", f"{name}: the controller's own commands tripped the guard: {port}"
        # The head stands still: the tool settles on its target.
        error = float(controller.get("position_error_norm", "nan"))
        assert error < 1e-3, f"{name}: settled error {error} m ({controller})"
    assert int(outcome["silent_0_5s"]["port"]["stale_joint_state_cycles"]) > 50, outcome["silent_0_5s"]
