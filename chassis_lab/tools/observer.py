"""An rclpy node that collects the plant's vehicle/state and diagnostics, for the launcher."""
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from .. import msgs_util as mu


class StateObserver(Node):
    """Keeps every vehicle/state snapshot by stamp (a re-sent state is kept once)."""

    def __init__(self, name='chassis_lab_observer', context=None):
        super().__init__(name, context=context)
        self.snapshots = {}
        self.last_status = None
        # Deep enough for 5 s of states at 1 kHz (Fast DDS keeps about 5000 per reader anyway).
        qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(JointState, 'vehicle/state', self.on_state, qos)
        self.create_subscription(DiagnosticArray, 'diagnostics', self.on_diagnostics, 50)

    def on_state(self, msg):
        snap = mu.decode_state(msg)
        self.snapshots[snap.stamp_ns] = snap

    def on_diagnostics(self, msg):
        for status in msg.status:
            if status.name == 'plant_node':
                self.last_status = status

    def ordered(self):
        """The snapshots in time order."""
        return [self.snapshots[k] for k in sorted(self.snapshots)]

    @property
    def latest_ns(self):
        """Stamp of the newest state seen (ns), or None."""
        return max(self.snapshots) if self.snapshots else None
