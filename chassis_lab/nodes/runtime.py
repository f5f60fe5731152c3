"""What every node shares: the two ends of main(), start (refusing bad parameters with exit
code 2; ending with the launcher that started it) and spin until Ctrl-C or an external
shutdown, then clean up; and decoding an incoming message, ignoring a malformed one with a
warning."""
import ctypes
import gc
import os
import signal
import sys

import rclpy
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor, TimeoutObject
from rclpy.subscription import Subscription
from rclpy.utilities import timeout_sec_to_nsec
from rclpy.impl.implementation_singleton import rclpy_implementation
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


class LeanExecutor(SingleThreadedExecutor):
    """A single-threaded executor that waits once per wake-up and then calls every ready timer,
    subscription and service of its nodes in place, in that order.

    rclpy's SingleThreadedExecutor makes a task of each callback and triggers its own guard
    condition before and after it, so each callback is followed by a second wait that finds
    nothing, the wait set built again from every entity in Python: in lockstep, where every
    message is a wake-up, that doubles a node's executor cost. What this loop does not call
    itself (tasks, clients, guard conditions of a node, waitables such as QoS event handlers)
    goes through rclpy's own path for that wake-up, as do ``spin_until_future_complete``'s
    timeouts. Signals end it as they end rclpy's (ExternalShutdownException).
    """

    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False):
        nodes = self.get_nodes()
        if (self._tasks or isinstance(timeout_sec, TimeoutObject)
                or any(any(map(self.can_execute, (*n.clients, *n.guards, *n.waitables)))
                       for n in nodes)):
            return super()._spin_once_impl(timeout_sec, wait_condition)
        if wait_condition():
            return
        timers = [t for n in nodes for t in n.timers if self.can_execute(t)]
        subs = [s for n in nodes for s in n.subscriptions if self.can_execute(s)]
        services = [s for n in nodes for s in n.services if self.can_execute(s)]
        guards = (self._guard, self._sigint_gc)
        # No entity is destroyed while this one thread waits: their handles are not held.
        wait_set = rclpy_implementation.WaitSet(len(subs), len(guards), len(timers), 0,
                                                len(services), 0, self._context.handle)
        wait_set.clear_entities()
        for sub in subs:
            wait_set.add_subscription(sub.handle)
        for timer in timers:
            wait_set.add_timer(timer.handle)
        for service in services:
            wait_set.add_service(service.handle)
        for guard in guards:
            wait_set.add_guard_condition(guard.handle)
        wait_set.wait(timeout_sec_to_nsec(timeout_sec))
        if self._is_shutdown:
            return
        if not self._context.ok():
            raise ExternalShutdownException()
        ready_timers = wait_set.get_ready_entities('timer')
        ready_subs = wait_set.get_ready_entities('subscription')
        ready_services = wait_set.get_ready_entities('service')
        for timer in timers:
            if timer.handle.pointer in ready_timers:
                with timer.handle:
                    if not timer.handle.is_timer_ready():
                        continue
                    timer.handle.call_timer()
                timer.callback()
        for sub in subs:
            if sub.handle.pointer in ready_subs:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                if taken is not None:
                    if sub._callback_type is Subscription.CallbackType.MessageOnly:
                        sub.callback(taken[0])
                    else:
                        sub.callback(*taken)
        for service in services:
            if service.handle.pointer in ready_services:
                with service.handle:
                    request, header = service.handle.service_take_request(service.srv_type.Request)
                if header is not None:
                    service.send_response(service.callback(request, service.srv_type.Response()),
                                          header)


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
        node = factory()
    except refused as e:
        text = str(e)
        text = text[len(name) + 2:] if text.startswith(f'{name}: ') else text
        print(f'{name}: error: {text}', file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(2)
    # Everything built so far (modules, numba's code, the node) lives to the end: out of the
    # collector's sight, so that its full collections do not scan it in the middle of a run.
    gc.freeze()
    return node


def decoded(node, decode, msg, topic):
    """``decode(msg)``, or None after a throttled warning naming ``topic`` and what is wrong
    (``msgs_util.MessageError``)."""
    try:
        return decode(msg)
    except mu.MessageError as e:
        node.get_logger().warn(f'ignored {topic}: {e}', throttle_duration_sec=1.0)
        return None


RCLError = rclpy_implementation.RCLError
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
        rclpy.spin(node, executor=LeanExecutor())
    except SPIN_ERRORS as e:
        if not interrupted(e):
            raise
    finally:
        if on_exit is not None:
            on_exit()
        node.destroy_node()
        rclpy.try_shutdown()
