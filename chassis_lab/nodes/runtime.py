"""What every node shares: the two ends of main(), start (refusing bad parameters with exit
code 2) and spin until Ctrl-C or an external shutdown, then clean up; and decoding an incoming
message, ignoring a malformed one with a warning."""
import sys

import rclpy
from rclpy.executors import ExternalShutdownException

from .. import msgs_util as mu


def start_node(name, factory, refused, args=None):
    """rclpy.init, then ``factory()``; an exception in ``refused`` (a bad parameter) prints
    ``name: error: ...`` and exits with code 2."""
    rclpy.init(args=args)
    try:
        return factory()
    except refused as e:
        print(f'{name}: error: {e}', file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(2)


def decoded(node, decode, msg, topic):
    """``decode(msg)``, or None after a throttled warning naming ``topic`` and what is wrong
    (``msgs_util.MessageError``)."""
    try:
        return decode(msg)
    except mu.MessageError as e:
        node.get_logger().warn(f'ignored {topic}: {e}', throttle_duration_sec=1.0)
        return None


def spin_until_shutdown(node, on_exit=None):
    """Spin ``node`` until SIGINT/SIGTERM or rclpy shutdown; call ``on_exit`` (also when spinning
    failed), destroy the node and shut rclpy down."""
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if on_exit is not None:
            on_exit()
        node.destroy_node()
        rclpy.try_shutdown()
