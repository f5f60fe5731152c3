"""An rclpy node that collects the plant's vehicle/state, for the launcher.

States are taken as serialized bytes and decoded after the run: the callback stays cheap, so the
observer keeps up with a 1 kHz plant even on a busy machine.
"""
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from .. import msgs_util as mu


class StateObserver(Node):
    """Keeps every vehicle/state message; :meth:`ordered` gives one snapshot per stamp."""

    def __init__(self, name='chassis_lab_observer', context=None):
        super().__init__(name, context=context)
        self.raw = []
        # Deep enough for 5 s of states at 1 kHz (Fast DDS keeps about 5000 per reader anyway).
        qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(JointState, 'vehicle/state', self.raw.append, qos, raw=True)

    def ordered(self):
        """The snapshots in time order, each stamp once (a re-sent state is kept once)."""
        snaps = {}
        for data in self.raw:
            snap = mu.decode_state(deserialize_message(data, JointState))
            snaps[snap.stamp_ns] = snap
        return [snaps[k] for k in sorted(snaps)]

    @property
    def received(self):
        """Number of state messages received so far (re-sent ones included)."""
        return len(self.raw)
