"""What every node shares: the two ends of main(), start (refusing bad parameters with exit
code 2; ending with the launcher that started it) and spin until Ctrl-C or an external
shutdown, then clean up; and decoding an incoming message, ignoring a malformed one with a
warning."""
import ctypes
import os
import signal
import sys

import rclpy
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from .. import msgs_util as mu


class LeanNode(Node):
    """A Node whose publishers and subscriptions have no QoS event handlers unless given some.

    rclpy gives each publisher and subscription two by default (they log an incompatible QoS
    offer or type), and the executor adds every one of them to its wait set at each wait,
    several times a lockstep step: in the whole graph they cost 10–25 % of the nodes' CPU.
    Our nodes' QoS pairs are fixed and tested; ``ros2 topic info -v`` shows the offers.
    """

    def create_publisher(self, *args, event_callbacks=None, **kwargs):
        events = event_callbacks or PublisherEventCallbacks(use_default_callbacks=False)
        return super().create_publisher(*args, event_callbacks=events, **kwargs)

    def create_subscription(self, *args, event_callbacks=None, **kwargs):
        events = event_callbacks or SubscriptionEventCallbacks(use_default_callbacks=False)
        return super().create_subscription(*args, event_callbacks=events, **kwargs)


#: set by the launcher to its process id in each node it starts (tools.graph.NodeProcesses)
PARENT_ENV = 'CHASSIS_LAB_PARENT_PID'
_PR_SET_PDEATHSIG = 1     # linux/prctl.h


def end_with_parent(name):
    """For a node the launcher started (``CHASSIS_LAB_PARENT_PID`` set): have Linux send it
    SIGTERM when the launcher dies, however it dies (SIGKILL, a closed terminal), and exit at
    once if it has died already. SIGTERM ends a node as cleanly as Ctrl-C (a recording is
    closed). The signal comes when the launcher's thread that started the node ends, which for
    ``chassis-lab run`` is its main thread. Elsewhere (no variable, not Linux): nothing."""
    parent = os.environ.get(PARENT_ENV)
    if not parent or not sys.platform.startswith('linux'):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
        print(f'{name}: warning: cannot follow the launcher (prctl: '
              f'{os.strerror(ctypes.get_errno())})', file=sys.stderr)
    if os.getppid() != int(parent):     # the launcher ended before the line above
        print(f'{name}: the launcher (pid {parent}) has ended; exiting', file=sys.stderr)
        sys.exit(1)


def start_node(name, factory, refused, args=None):
    """rclpy.init, then ``factory()``; an exception in ``refused`` (a bad parameter) prints
    ``name: error: ...`` and exits with code 2. A node the launcher started ends with it
    (:func:`end_with_parent`)."""
    end_with_parent(name)
    rclpy.init(args=args)
    try:
        return factory()
    except refused as e:
        text = str(e)
        text = text[len(name) + 2:] if text.startswith(f'{name}: ') else text
        print(f'{name}: error: {text}', file=sys.stderr)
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


RCLError = _rclpy.RCLError
#: what spinning raises when SIGINT/SIGTERM shuts a node down (see :func:`interrupted`)
SPIN_ERRORS = (KeyboardInterrupt, ExternalShutdownException, RCLError)


def interrupted(error):
    """True when ``error`` (one of :data:`SPIN_ERRORS`) is how a shutdown by SIGINT/SIGTERM
    shows: KeyboardInterrupt, ExternalShutdownException, or an rclpy error of a callback that
    was publishing as the context went down ("publisher's context is invalid")."""
    return not isinstance(error, RCLError) or not rclpy.ok()


def spin_until_shutdown(node, on_exit=None):
    """Spin ``node`` until SIGINT/SIGTERM or rclpy shutdown; call ``on_exit`` (also when spinning
    failed), destroy the node and shut rclpy down."""
    try:
        rclpy.spin(node)
    except SPIN_ERRORS as e:
        if not interrupted(e):
            raise
    finally:
        if on_exit is not None:
            on_exit()
        node.destroy_node()
        rclpy.try_shutdown()
