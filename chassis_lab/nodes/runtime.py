"""The end of every node's main(): spin until Ctrl-C or an external shutdown, then clean up."""
import rclpy
from rclpy.executors import ExternalShutdownException


def spin_until_shutdown(node):
    """Spin ``node`` until SIGINT/SIGTERM or rclpy shutdown; destroy it and shut rclpy down."""
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    node.destroy_node()
    rclpy.try_shutdown()
