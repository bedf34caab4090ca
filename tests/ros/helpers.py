"""An rclpy client of the stork node: publishes grasps of the dataset or of a bag, collects
posteriors, decisions and label requests, calls the services."""
import pathlib
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy, HistoryPolicy
from sensor_msgs.msg import ChannelFloat32, JointState
from stork_msgs.msg import ClassPosterior, GraspDecision, GraspEvent, LabelRequest, TactileState
from stork_msgs.srv import ForgetClass, LabelFeedback, ListClasses, SaveModels

JOINTS = ["r_hand_finger", "r_thumb_oppose", "r_thumb_proximal", "r_thumb_distal",
          "r_index_proximal", "r_index_distal", "r_middle_proximal", "r_middle_distal", "r_pinky"]
FINGERS = ["thumb", "index", "middle", "ring", "little"]
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


def icub_layout():
    """The iCub right hand's layout as stork's files and fleet records carry it (postcard:
    the name, the joint names, the patches with their taxel counts)."""
    def varint(n):
        out = bytearray()
        while True:
            b, n = n & 0x7F, n >> 7
            out.append(b | (0x80 if n else 0))
            if not n:
                return bytes(out)

    def text(s):
        return varint(len(s.encode())) + s.encode()
    return (text("icub_right_hand") + varint(len(JOINTS)) + b"".join(text(j) for j in JOINTS)
            + varint(len(FINGERS)) + b"".join(text(f) + varint(12) for f in FINGERS))


def read_grasp(path):
    """Time slices of a dataset file: (9 encoders, 5 x 12 raw taxels)."""
    lines = [l.split() for l in pathlib.Path(path).read_text().splitlines() if l.strip()]
    assert lines[0] == ["-10000"]
    body = lines[1:]
    return [([float(v) for v in body[i]], [[float(v) for v in body[i + 2 + f]] for f in range(5)])
            for i in range(0, len(body), 7)]


def bag_grasps(path):
    """The grasps of a bag of grasps (bags/README.md), in its order: (true label, time slices as
    read_grasp gives them: 9 encoders in JOINTS order, 5 x 12 raw taxels in FINGERS order)."""
    from rosbags.highlevel import AnyReader
    grasps, slices, joints = [], None, None
    with AnyReader([pathlib.Path(path)]) as reader:
        for conn, _, raw in reader.messages():
            m = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/stork/grasp_event":
                if m.event == GraspEvent.START:
                    slices = []
                else:
                    grasps.append([None, slices])
            elif conn.topic == "/joint_states":
                joints = dict(zip(m.name, m.position))
            elif conn.topic == "/tactile_states":
                taxels = {s.name: [float(v) for v in s.values] for s in m.sensors}
                slices.append(([float(joints[j]) for j in JOINTS], [taxels[f] for f in FINGERS]))
            elif conn.topic == "/stork/true_label":
                grasps[-1][0] = m.data
    return [(label, s) for label, s in grasps]


class Client(Node):
    def __init__(self, tactile_type=TactileState, joints=JOINTS, fingers=FINGERS, ns=""):
        """`tactile_type`: the message class published on /tactile_states; `joints` and
        `fingers`: the iCub joints and fingertips the client's hand has (the others of the
        dataset's slices are left out of its messages); `ns`: the node's namespace (e.g.
        `/robot_a`; "" for the root)."""
        super().__init__("stork_test_client" + ns.replace("/", "_"))
        self.tactile_type = tactile_type
        self.hand_joints, self.hand_fingers = list(joints), list(fingers)
        self.joints = self.create_publisher(JointState, f"{ns}/joint_states", qos_profile_sensor_data)
        self.tactile = self.create_publisher(tactile_type, f"{ns}/tactile_states", qos_profile_sensor_data)
        self.events = self.create_publisher(GraspEvent, f"{ns}/stork/grasp_event", RELIABLE)
        self.posteriors, self.decisions, self.diagnostics, self.label_requests = [], [], [], []
        self.create_subscription(ClassPosterior, f"{ns}/stork/posterior", self.posteriors.append, RELIABLE)
        self.create_subscription(GraspDecision, f"{ns}/stork/decision", self.decisions.append, RELIABLE)
        self.create_subscription(LabelRequest, f"{ns}/stork/label_request", self.label_requests.append, RELIABLE)
        self.create_subscription(DiagnosticArray, f"{ns}/diagnostics", self.diagnostics.append, RELIABLE)
        self.rosout = []
        self.create_subscription(Log, "/rosout", self.rosout.append, RELIABLE)
        self.label_cli = self.create_client(LabelFeedback, f"{ns}/stork/label")
        self.list_cli = self.create_client(ListClasses, f"{ns}/stork/list_classes")
        self.forget_cli = self.create_client(ForgetClass, f"{ns}/stork/forget_class")
        self.save_cli = self.create_client(SaveModels, f"{ns}/stork/save_models")
        self.clock_t = 1000.0

    def spin_for(self, seconds):
        end = time.time() + seconds
        while time.time() < end:
            rclpy.spin_once(self, timeout_sec=0.01)

    def spin_until(self, cond, timeout=10.0):
        end = time.time() + timeout
        while time.time() < end:
            if cond():
                return True
            rclpy.spin_once(self, timeout_sec=0.01)
        return cond()

    def wait_connected(self, timeout=45.0):
        # Generous: several nodes discovering each other at once on two busy cores can take
        # tens of seconds; a connected node returns at once.
        ok = self.spin_until(lambda: all(
            p.get_subscription_count() > 0 for p in (self.joints, self.tactile, self.events)) and all(
            c.service_is_ready() for c in (self.label_cli, self.list_cli, self.forget_cli, self.save_cli)),
            timeout)
        assert ok, "the stork node's topics and services were not discovered"
        # A node killed by an earlier test is still discovered until its lease ends, so the
        # counts above can be its endpoints: an answer comes only from a running node, and its
        # endpoints are matched with this client's by then. A request sent before the running
        # node's server was matched never reaches it, so the question is asked again.
        end = time.time() + timeout
        while True:
            fut = self.list_cli.call_async(ListClasses.Request())
            if self.spin_until(fut.done, 1.0):
                break
            assert time.time() < end, "no running stork node answers"
        self.spin_for(0.3)

    def stamp(self, msg, t):
        # Rounded to the nanosecond as a whole, so a fraction that rounds up carries a second.
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)
        msg.header.frame_id = "r_hand"

    def joint_msg(self, t, enc):
        """A joint state of the client's joints, from the 9 iCub encoder values."""
        m = JointState()
        self.stamp(m, t)
        m.name = list(self.hand_joints)
        m.position = [float(enc[JOINTS.index(j)]) for j in self.hand_joints]
        return m

    def tactile_msg(self, t, taxels):
        """A tactile state of the client's fingertips, from the 5 iCub fingertips' taxels."""
        m = self.tactile_type()
        self.stamp(m, t)
        m.sensors = [ChannelFloat32(name=n, values=[float(v) for v in taxels[FINGERS.index(n)]])
                     for n in self.hand_fingers]
        return m

    def event(self, kind, grasp_id):
        m = GraspEvent()
        self.stamp(m, self.clock_t)
        m.event = kind
        m.grasp_id = grasp_id
        self.events.publish(m)

    def send_grasp(self, slices, grasp_id, period=0.02):
        """START, per slice a joint state then a tactile state, END; waits for the decision."""
        n_dec = len([d for d in self.decisions if d.grasp_id == grasp_id and not d.early])
        self.event(GraspEvent.START, grasp_id)
        self.spin_for(0.05)
        for enc, taxels in slices:
            self.clock_t += 0.1
            self.joints.publish(self.joint_msg(self.clock_t - 0.01, enc))
            self.spin_for(period / 2)
            self.tactile.publish(self.tactile_msg(self.clock_t, taxels))
            self.spin_for(period / 2)
        self.spin_for(0.1)
        self.event(GraspEvent.END, grasp_id)
        ok = self.spin_until(lambda: len([d for d in self.decisions
                                          if d.grasp_id == grasp_id and not d.early]) > n_dec)
        assert ok, f"no decision for grasp {grasp_id}"
        return [d for d in self.decisions if d.grasp_id == grasp_id and not d.early][-1]

    def diagnostics_values(self):
        """Every key and value of the /diagnostics reports received so far (the latest wins)."""
        return {kv.key: kv.value for d in self.diagnostics for s in d.status for kv in s.values}

    def call(self, client, request, timeout=10.0):
        fut = client.call_async(request)
        ok = self.spin_until(fut.done, timeout)
        assert ok, f"no response from {client.srv_name}"
        return fut.result()

    def label(self, grasp_id, label):
        return self.call(self.label_cli, LabelFeedback.Request(grasp_id=grasp_id, label=label))

    def list_classes(self):
        return self.call(self.list_cli, ListClasses.Request())
