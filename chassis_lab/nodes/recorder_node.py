"""recorder_node: records every topic of the graph (or a chosen few) to one MCAP file.

Topics are found by discovery, also those that appear later, and taken as serialized messages;
the subscription QoS adapts to the publishers' offers as rosbag2's does. Per-topic counts go to
diagnostics while it runs and to the log and the file when it stops (SIGINT or SIGTERM).
"""
import os

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from diagnostic_msgs.msg import DiagnosticArray

from .. import msgs_util as mu
from ..bag.qos import from_rclpy, request_for
from ..bag.recorder import RECORDER_NODE, RECORDER_PARAMS, RecordingSession, default_output
from ..bag.topics import TopicFilter
from ..core.params import ParameterError, comma_list
from .ros_params import declare_and_validate
from .runtime import LeanNode, spin_until_shutdown, start_node


class RecorderNode(LeanNode):

    def __init__(self):
        super().__init__(RECORDER_NODE)
        self.values = v = declare_and_validate(self, RECORDER_PARAMS)
        self.filter = TopicFilter(comma_list(v['topics']), v['exclude'])
        output = v['output'] or default_output()
        if os.path.lexists(output) and not v['overwrite']:
            raise ParameterError(f'{output} exists; name another output or set overwrite:=true')
        self.session = RecordingSession(output, v['chunk_size'], v['compression'])
        self.skipped = set()
        self.diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        # Wall-clock timers: on simulation time, the node clock stands still until the plant runs.
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(v['discovery_period'], self.discover, clock=wall)
        if v['flush_period'] > 0:
            self.create_timer(v['flush_period'], self.session.writer.flush, clock=wall)
        if v['status_period'] > 0:
            self.create_timer(v['status_period'], self.publish_status, clock=wall)
        self.get_logger().info(f'recording to {self.session.path}')
        self.discover()

    def discover(self):
        for topic, types in self.get_topic_names_and_types():
            if topic in self.session.counts or topic in self.skipped or not self.filter.wants(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue   # only subscribers so far: the offers to adapt to are not known yet
            if len(types) != 1:
                self._skip(topic, f'it has several types ({", ".join(types)})')
                continue
            try:
                cls = mu.message_class(types[0])
            except LookupError:
                self._skip(topic, f'its type {types[0]} is not installed here')
                continue
            offers = [from_rclpy(p.qos_profile) for p in publishers]
            type_hash = str(publishers[0].topic_type_hash)
            try:
                self.session.add_topic(topic, types[0], offers, type_hash)
            except LookupError as e:   # no .msg definition to store
                self._skip(topic, str(e))
                continue
            events = SubscriptionEventCallbacks(
                message_lost=lambda info, t=topic: self.session.lost(t, info.total_count_change),
                use_default_callbacks=False)
            self.create_subscription(cls, topic, lambda data, t=topic: self.on_message(t, data),
                                     request_for(offers, self.values['queue_depth']), raw=True,
                                     event_callbacks=events)
            self.get_logger().info(f'recording {topic} ({types[0]})')

    def _skip(self, topic, why):
        self.skipped.add(topic)
        self.get_logger().warn(f'not recording {topic}: {why}')

    def on_message(self, topic, data):
        self.session.take(topic, data, self.get_clock().now().nanoseconds)

    def publish_status(self):
        values = {f'{t} received': c.received for t, c in self.session.counts.items()}
        values.update({f'{t} lost': c.lost for t, c in self.session.counts.items() if c.lost})
        self.diag_pub.publish(mu.diagnostics_msg(self.get_clock().now().nanoseconds, RECORDER_NODE,
                                                 mu.LEVEL_OK, 'recording', values))

    def close(self):
        """Finish the file and print the counts (rclpy may be shut down by now: plain print)."""
        self.session.close()
        print('\n'.join(self.session.report() + [f'closed {self.session.path}']), flush=True)


def main(args=None):
    node = start_node(RECORDER_NODE, RecorderNode, (ParameterError, OSError), args)
    spin_until_shutdown(node, on_exit=node.close)


if __name__ == '__main__':
    main()
