"""A node spun in the background of another program (the run command's watcher, tests,
benchmarks), in its own rclpy Context.
"""
import os
import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

__all__ = ['BackgroundNode', 'call_service']


class BackgroundNode:
    """A node in its own rclpy Context, spun by a SingleThreadedExecutor in a daemon thread.

    For watchers and probes inside another program (the ``run`` command, tests, benchmarks):
    a fresh Context never touches rclpy's default context or its signal handlers. Entities may
    be created on ``self.node`` while it spins. Use as a context manager, or call
    :meth:`close`.

    Parameters
    ----------
    name : str
        Node name.
    domain_id : int, optional
        ROS domain (default: ``ROS_DOMAIN_ID`` of the environment).
    localhost : bool
        Discover peers on this machine only (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
        read by rcl at initialisation; the environment is restored afterwards).
    """

    def __init__(self, name, domain_id=None, localhost=False):
        old = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
        if localhost:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        try:
            self.context = rclpy.Context()
            rclpy.init(context=self.context, domain_id=domain_id)
        finally:
            if localhost and old is None:
                del os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']
            elif localhost:
                os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = old
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=f'{name}-spin', daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            while not self._stop.is_set() and self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass

    def close(self):
        """Stop spinning, destroy the node and shut the context down."""
        self._stop.set()
        self._thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


#: How often :func:`wait_for_service` looks for the server [s] (rclpy's own
#: ``Client.wait_for_service`` sleeps 0.25 s between looks: ros2/rclpy#58).
SERVICE_POLL_S = 0.01


def wait_for_service(client, timeout, poll=SERVICE_POLL_S):
    """``client.wait_for_service(timeout)`` looking every ``poll`` s instead of every 0.25 s
    (a quarter of a second on the start of every run); True once the server is ready.
    """
    t_end = time.monotonic() + timeout
    context = getattr(client, 'context', None)
    while not client.service_is_ready():
        if time.monotonic() >= t_end or (context is not None and not context.ok()):
            return client.service_is_ready()
        time.sleep(poll)
    return True


def call_service(client, request, timeout, resend=None, done=None):
    """Call a service from a program whose node spins in the background; the response, or
    None when none came within ``timeout`` [s] (the service unavailable, or no answer).

    ``resend`` [s]: send the request again after so long without an answer (idempotent
    services only). A service is "available" to a client as soon as the client sees it,
    possibly before the server has matched the client's response reader, and rmw_fastrtps
    drops an answer it cannot deliver within 100 ms (seen under load). ``done``: a callable
    that tells the request took effect without its answer (the server's status says so):
    then nothing is sent again, and the call returns True once no answer came in ``resend``.
    """
    t_end = time.monotonic() + timeout
    if not wait_for_service(client, timeout):
        return None
    answer = threading.Event()
    answered = []
    while True:
        future = client.call_async(request)
        future.add_done_callback(lambda f: (answered.append(f), answer.set()))
        left = t_end - time.monotonic()
        if answer.wait(max(0.0, min(left, resend or left))):
            return answered[0].result()
        if time.monotonic() >= t_end:
            return None
        if done is not None and done():
            return True
