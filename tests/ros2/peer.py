"""A real ROS 2 peer for Tandem's interoperability tests: ROS 2 Jazzy's rclpy (Fast DDS).

The peer plays everything around Tandem: a head tracker (PoseStamped), a depth camera
(640x480 Image + CameraInfo), the robot (JointState, integrating Tandem's commands back into
its state: a perfect position-controlled arm), the operator's menu (mode, theta_d), and a
listener on every topic Tandem publishes.
"""

import array
import math
import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy, qos_profile_sensor_data

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64, Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

REPO = Path(__file__).resolve().parents[2]
JOINTS = [f"arm_joint_{i}" for i in range(1, 8)]
Q0 = [math.radians(a) for a in (0.0, -20.0, 0.0, 90.0, 0.0, -40.0, 0.0)]
# The operator of the paper's experiment 1: 1.35 m in front of the robot, eyes 0.85 m above
# the table, looking at the workspace.
HEAD = (1.35, 0.0, 0.85)
LOOK_AT = (0.4, 0.0, 0.55)
CAMERA_POS = (1.06, -1.06, 0.4)
CAMERA_LOOK_AT = (0.2, 0.0, 0.5)
W, H, FX, CX, CY = 640, 480, 525.0, 319.5, 239.5


def look_rotation(eye, target, up=(0.0, 0.0, 1.0)):
    """Rotation (columns x, y, z in W) whose z axis looks from eye to target."""
    z = np.subtract(target, eye).astype(float)
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def quaternion_xyzw(r):
    """Unit quaternion of a rotation matrix (Shepperd)."""
    t = np.trace(r)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        return ((r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s)
    i = int(np.argmax(np.diag(r)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k]) * 2
    q = [0.0] * 4
    q[i] = 0.25 * s
    q[j] = (r[j, i] + r[i, j]) / s
    q[k] = (r[k, i] + r[i, k]) / s
    q[3] = (r[k, j] - r[j, k]) / s
    return tuple(q)


def write_config(directory: Path, domain: int, camera: bool, extra: str = "", cameras: int = 1) -> Path:
    """A node configuration for the tests (loopback DDS, the test's domain)."""
    cams = ""
    if camera:
        rows = ", ".join("[" + ", ".join(f"{v:.15f}" for v in row) + "]" for row in camera_rotation())
        (directory / "camera.toml").write_text(
            f"""[intrinsics]
width = {W}
height = {H}
fx = {FX}
fy = {FX}
cx = {CX}
cy = {CY}
[range]
min_m = 0.4
max_m = 4.0
[pose]
translation = [{CAMERA_POS[0]}, {CAMERA_POS[1]}, {CAMERA_POS[2]}]
rotation = [{rows}]
"""
        )
        cams = """
[[camera]]
file = "camera.toml"
image_topic = "/camera/depth/image_raw"
info_topic = "/camera/depth/camera_info"
frame_id = "camera_depth_optical_frame"
"""
        # Further cameras: the same description, images only (no camera info).
        for k in range(2, cameras + 1):
            cams += f"""
[[camera]]
file = "camera.toml"
image_topic = "/camera{k}/depth/image_raw"
"""
    path = directory / "tandem-ros.toml"
    path.write_text(
        f"""[node]
domain_id = {domain}
[robot]
model = "lwr4"
joint_names = {JOINTS!r}
ignore_joints = ["gripper_finger"]
{extra}
{cams}
""".replace("'", '"')
    )
    return path


def camera_rotation():
    """Optical-frame rotation camera -> W of the test camera (x right, y down, z forward)."""
    # look_rotation's x = z × up is "right" and y = z × x "down": already the optical frame.
    return look_rotation(CAMERA_POS, CAMERA_LOOK_AT)


class Tandem:
    """The real `tandem ros` binary, started with a configuration."""

    def __init__(self, config: Path, duration: float = 0.0):
        binary = os.environ.get("TANDEM_BIN", str(REPO / "target" / "debug" / "tandem"))
        args = [binary, "ros", "--config", str(config)]
        if duration:
            args += ["--duration", str(duration)]
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def alive(self):
        return self.proc.poll() is None

    def finish(self, timeout=20.0):
        """Waits for the end of a --duration run; returns (figures, stderr)."""
        out, err = self.proc.communicate(timeout=timeout)
        figures = {}
        for line in out.splitlines():
            k, _, v = line.partition(": ")
            figures[k] = float(v)
        return figures, err

    def kill(self):
        if self.alive():
            self.proc.kill()
            self.proc.wait()


def stamp(t: float) -> Time:
    sec = int(t)
    return Time(sec=sec, nanosec=int((t - sec) * 1e9))


class Peer:
    """The ROS 2 world around Tandem, spinning in a thread of its own."""

    def __init__(self, domain, name="peer", joint_rate=200.0, head_rate=100.0):
        # A context of its own per test: its own DDS participant on the test's domain.
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        n = self.node
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        self.lock = threading.Lock()
        self.q = list(Q0)
        self.qd = [0.0] * 7
        self.head = None  # (position, rotation) or None: silent
        self.head_changes = []  # publication time of the first sample of each new head pose
        self.head_last_stamp = None  # header stamp (s) of the last head pose published
        self._head_sent = None
        self.depth_mm = None  # np.uint16 array HxW or None: no camera
        self.depth2_mm = None  # the second camera's frames (or None)
        self.joints_silent = False
        self.depth_sent = 0
        self.commands = []  # (receive time, data)
        self.trajectories = []
        self.diagnostics = []
        self.targets = []
        self.clearances = []
        self.markers = []
        self.joint_states = []  # what anybody else publishes on /joint_states (Tandem on FRI)
        self.head_pub = n.create_publisher(PoseStamped, "/tandem/head_pose", qos_profile_sensor_data)
        self.joint_pub = n.create_publisher(JointState, "/joint_states", qos_profile_sensor_data)
        self.image_pub = n.create_publisher(Image, "/camera/depth/image_raw", qos_profile_sensor_data)
        self.image2_pub = n.create_publisher(Image, "/camera2/depth/image_raw", qos_profile_sensor_data)
        self.info_pub = n.create_publisher(CameraInfo, "/camera/depth/camera_info", qos_profile_sensor_data)
        self.mode_pub = n.create_publisher(String, "/tandem/mode", reliable)
        self.theta_pub = n.create_publisher(Float64, "/tandem/theta_d", reliable)
        n.create_subscription(Float64MultiArray, "/forward_position_controller/commands", self._on_command, reliable)
        n.create_subscription(JointTrajectory, "/joint_trajectory_controller/joint_trajectory", self._on_trajectory, reliable)
        n.create_subscription(DiagnosticArray, "/diagnostics", lambda m: self._keep(self.diagnostics, m), reliable)
        n.create_subscription(PointStamped, "/tandem/target", lambda m: self._keep(self.targets, m), reliable)
        n.create_subscription(Float64MultiArray, "/tandem/clearances", lambda m: self._keep(self.clearances, m), reliable)
        n.create_subscription(MarkerArray, "/tandem/markers", lambda m: self._keep(self.markers, m), reliable)
        n.create_subscription(JointState, "/joint_states", self._on_joint_state, qos_profile_sensor_data)
        n.create_timer(1.0 / joint_rate, self._publish_joints)
        n.create_timer(1.0 / head_rate, self._publish_head)
        n.create_timer(1.0 / 30.0, self._publish_depth)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def now(self) -> float:
        return time.time()

    def _keep(self, store, msg):
        with self.lock:
            store.append((time.time(), msg))
            del store[:-2000]

    def _on_joint_state(self, msg):
        if "gripper_finger" not in msg.name:  # not the peer's own
            self._keep(self.joint_states, msg)

    def _on_command(self, msg):
        # The simulated robot reaches every position command exactly.
        with self.lock:
            data = list(msg.data)
            if len(data) == 7:
                self.q = data
            self.commands.append((time.time(), data))
            del self.commands[:-20000]

    def _on_trajectory(self, msg):
        with self.lock:
            if msg.points and len(msg.points[0].velocities) == 7:
                self.qd = list(msg.points[0].velocities)
            self.trajectories.append((time.time(), msg))
            del self.trajectories[:-2000]

    def _publish_joints(self):
        if self.joints_silent:
            return
        m = JointState()
        m.header.stamp = stamp(self.now())
        with self.lock:
            m.name = JOINTS + ["gripper_finger"]
            m.position = self.q + [0.01]
            m.velocity = self.qd + [0.0]
        self.joint_pub.publish(m)

    def head_msg(self, position, rotation, t=None):
        m = PoseStamped()
        m.header.stamp = stamp(self.now() if t is None else t)
        m.header.frame_id = "world"
        m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, position)
        x, y, z, w = quaternion_xyzw(rotation)
        m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = x, y, z, w
        return m

    def _publish_head(self):
        with self.lock:
            head = self.head
        if head is not None:
            msg = self.head_msg(*head)
            self.head_pub.publish(msg)
            with self.lock:
                self.head_last_stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            if head is not self._head_sent:
                self._head_sent = head
                with self.lock:
                    self.head_changes.append(time.time())

    def set_head(self, position, look_at=LOOK_AT):
        with self.lock:
            self.head = None if position is None else (position, look_rotation(position, look_at))

    def camera_info(self, fx=FX):
        m = CameraInfo()
        m.header.stamp = stamp(self.now())
        m.header.frame_id = "camera_depth_optical_frame"
        m.width, m.height = W, H
        m.distortion_model = "plumb_bob"
        m.d = [0.0] * 5
        m.k = [fx, 0.0, CX, 0.0, fx, CY, 0.0, 0.0, 1.0]
        m.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        m.p = [fx, 0.0, CX, 0.0, 0.0, fx, CY, 0.0, 0.0, 0.0, 1.0, 0.0]
        return m

    def image_msg(self, depth_mm, encoding="16UC1"):
        m = Image()
        m.header.stamp = stamp(self.now())
        m.header.frame_id = "camera_depth_optical_frame"
        m.height, m.width = depth_mm.shape
        if encoding == "32FC1":
            raw = (depth_mm.astype(np.float32) / 1000.0).astype("<f4").tobytes()
            m.step = m.width * 4
        else:
            raw = depth_mm.astype("<u2").tobytes()
            m.step = m.width * 2
        m.encoding = encoding
        m.is_bigendian = 0
        m.data = array.array("B", raw)
        return m

    def _publish_depth(self):
        with self.lock:
            depth, depth2 = self.depth_mm, self.depth2_mm
        if depth is not None:
            self.info_pub.publish(self.camera_info())
            self.image_pub.publish(self.image_msg(depth))
            self.depth_sent += 1
        if depth2 is not None:
            self.image2_pub.publish(self.image_msg(depth2, "32FC1"))

    def set_depth(self, depth_mm):
        with self.lock:
            self.depth_mm = depth_mm

    def wait_for(self, predicate, timeout, what):
        end = time.time() + timeout
        while time.time() < end:
            with self.lock:
                if predicate():
                    return
            time.sleep(0.01)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def latest_status(self, name):
        """The latest diagnostics status `name` as (level, message, {key: value})."""
        with self.lock:
            for _, arr in reversed(self.diagnostics):
                for s in arr.status:
                    if s.name == name:
                        return s.level, s.message, {kv.key: kv.value for kv in s.values}
        return None

    def close(self):
        self.executor.shutdown()
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self.context.try_shutdown()


def wall_mm(distance_m=3.5):
    """A 640x480 frame of a wall at `distance_m` (uint16 millimetres)."""
    return np.full((H, W), int(distance_m * 1000), dtype=np.uint16)
