"""A single-threaded executor that keeps its wait set and runs callbacks directly.

rclpy's ``SingleThreadedExecutor`` rebuilds its list of entities and its wait set on every
wake-up, wraps each callback in a ``Task``, and triggers its own guard condition twice per
callback, which wakes it again at once. For a node that answers every sample at 800 Hz that
is most of its CPU: on this project's 2-core machine a node that takes a JointState and
publishes one back used about 640 us of CPU per sample under ``SingleThreadedExecutor``
and about 300 us under this one (bench/bench_closed_loop_realtime.py has the loop figures).

:class:`StaticExecutor` collects the entities of its nodes once (again only after it is
woken because a node was added or removed or created or destroyed an entity, as rclpy
does for every such change), keeps their handles open between waits, and calls each ready
callback in place. It runs subscriptions, timers, services, clients, guard conditions and
waitables (the QoS event handlers), and tasks from :meth:`create_task`; services and event
handlers are polled (``event_poll_period_s``), the others are in every wait. Callbacks run
one at a time, so callback groups have no effect. It is a drop-in for ``spin``, ``spin_once`` and
``spin_until_future_complete``. Entities destroyed while it holds them are destroyed when it
lets them go: at its next wake-up, at the end of :meth:`spin`, or at :meth:`shutdown`.
"""

from __future__ import annotations

from contextlib import ExitStack
import gc
import inspect
import time
from typing import Any, Callable
import warnings

from rclpy.context import Context
from rclpy.event_handler import EventHandler
from rclpy.exceptions import InvalidHandle
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    SingleThreadedExecutor,
    TimeoutObject,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription
from rclpy.utilities import timeout_sec_to_nsec
from rclpy.waitable import NumberOfEntities

from beam_msgs_py.checks import nonnegative_number, one_of
from beam_msgs_py.params import text_descriptor


class _Plan:
    """The entities of one wait set, their handles held open, and pointer -> entity maps."""

    def __init__(self, executor: StaticExecutor) -> None:
        self.stack = ExitStack()
        self.subscriptions: dict[int, Subscription] = {}
        self.timers: dict[int, Any] = {}
        self.clients: dict[int, Any] = {}
        self.services: dict[int, Any] = {}
        self.guards: dict[int, Any] = {}
        self.waitables: list[Any] = []
        """Waitables other than QoS event handlers: in every wait."""
        self.events: list[Any] = []
        """The QoS event handlers: in a wait only when an event poll is due."""
        nodes = executor.get_nodes()
        try:
            self._collect(executor, nodes)
        except BaseException:
            self.stack.close()
            raise

    def _hold(self, handle: Any) -> bool:
        try:
            self.stack.enter_context(handle)
        except InvalidHandle:
            return False
        return True

    def _collect(self, executor: StaticExecutor, nodes: list[Any]) -> None:
        count = NumberOfEntities()
        for node in nodes:
            for kind, entities in (('subscriptions', node.subscriptions),
                                   ('timers', node.timers), ('clients', node.clients),
                                   ('services', node.services), ('guards', node.guards)):
                table = getattr(self, kind)
                for entity in entities:
                    if self._hold(entity.handle):
                        table[entity.handle.pointer] = entity
            for waitable in node.waitables:
                if self._hold(waitable):
                    held = self.events if isinstance(waitable, EventHandler) else self.waitables
                    held.append(waitable)
                    count += waitable.get_num_entities()
        for guard in (executor._guard, executor._sigint_gc):
            if guard is not None and self._hold(guard.handle):
                self.guards[guard.handle.pointer] = guard
        context_handle = executor.context.handle
        if context_handle is None:          # the context is destroyed: nothing to wait on
            raise ExternalShutdownException()
        self.stack.enter_context(context_handle)
        self.wait_set = _rclpy.WaitSet(
            count.num_subscriptions + len(self.subscriptions),
            count.num_guard_conditions + len(self.guards),
            count.num_timers + len(self.timers),
            count.num_clients + len(self.clients),
            count.num_services + len(self.services),
            count.num_events,
            executor.context.handle)
        self.entries = (
            [(self.wait_set.add_subscription, e.handle) for e in self.subscriptions.values()]
            + [(self.wait_set.add_guard_condition, e.handle) for e in self.guards.values()]
            + [(self.wait_set.add_timer, e.handle) for e in self.timers.values()]
            + [(self.wait_set.add_client, e.handle) for e in self.clients.values()])
        self.polled_entries = [(self.wait_set.add_service, e.handle)
                               for e in self.services.values()]
        """The services: in a wait only when a poll is due, as the event handlers."""
        self.rebuild_pointer = executor._guard.handle.pointer

    def release(self) -> None:
        self.stack.close()


class StaticExecutor(Executor):
    """Single-threaded executor with a kept wait set (see the module docstring).

    A ready subscription has every waiting message taken and its callback called for each
    (at most :attr:`_burst_limit` per wake-up, so that timers still run), in order.

    Parameters
    ----------
    context : rclpy.context.Context, optional
        The default context if not given.
    wake_period_s : float, optional
        0 (default): wake for each message. > 0: wait at least this long [s] between
        wake-ups, letting messages gather, and take them all at once. Each wake-up of a
        process costs far more CPU than taking one more message, so a node that is not in
        the control loop (an estimator) spends much less CPU per sample this way, at the
        price of answering up to a period later.
    event_poll_period_s : float, optional
        How often the QoS event handlers (incompatible QoS or type, and any event callbacks
        a node set) and the services are part of a wait [s]; 0: in every wait, as rclpy
        does. Every publisher and subscription has two event handlers, and adding and
        checking them took about half of a wake-up's CPU in a node with nine of them; every
        node has six parameter services, which cost a lockstep plant with its excitation
        about 30 us a sample in two waits. An event's status stays set in the middleware
        until it is taken, and a request waits in its service until it is taken, so a poll
        every 0.1 s (the default) delays a callback or an answer by at most that.
    """

    _burst_limit = 1000

    def __init__(self, *, context: Context | None = None, wake_period_s: float = 0.0,
                 event_poll_period_s: float = 0.1) -> None:
        wake_period_s = nonnegative_number('wake_period_s', wake_period_s)
        event_poll_period_s = nonnegative_number('event_poll_period_s', event_poll_period_s)
        super().__init__(context=context)
        self._plan: _Plan | None = None
        self._wake_period_s = wake_period_s
        self._next_wake = 0.0
        self._event_poll_period_s = event_poll_period_s
        self._next_event_poll = 0.0
        self._polling_events = False
        self._stale_plan = False

    def __del__(self) -> None:
        if hasattr(self, '_sigint_gc'):     # not when __init__ refused its arguments
            super().__del__()  # type: ignore[no-untyped-call]  # rclpy leaves it unannotated

    def missing_internals(self) -> list[str]:
        """The rclpy internals this executor relies on (checked against rclpy 7.1.6, Jazzy)
        that this rclpy does not have; empty when it can run."""
        needed = {
            'Executor._guard': hasattr(self, '_guard'),
            'Executor._sigint_gc': hasattr(self, '_sigint_gc'),
            'Executor._tasks': hasattr(self, '_tasks'),
            'Subscription.CallbackType': hasattr(Subscription, 'CallbackType'),
            '_rclpy.WaitSet': hasattr(_rclpy, 'WaitSet'),
        }
        return [name for name, present in needed.items() if not present]

    # -- Executor API ----------------------------------------------------------------------
    def wake(self) -> None:
        """An entity was created or destroyed (rclpy's nodes call this): the next wait
        collects the entities again, even when it comes before the guard condition is seen
        (a callback that destroys a publisher)."""
        self._stale_plan = True
        super().wake()

    def spin(self) -> None:
        """Run callbacks until the context or the executor shuts down."""
        try:
            while self._context.ok() and not self._is_shutdown:
                self.spin_once()
        finally:
            self._release()

    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Wait up to ``timeout_sec`` (None: forever) for work and run everything ready.

        Raises
        ------
        ExternalShutdownException
            The context was shut down (as rclpy's executors do).
        """
        if self._tasks:
            self._run_tasks()
        if self._is_shutdown:
            return
        if not self._context.ok():
            raise ExternalShutdownException()
        if self._stale_plan:
            self._stale_plan = False
            self._release()
        plan = self._plan
        if plan is None:
            plan = self._plan = _Plan(self)
        wait_set = plan.wait_set
        wait_set.clear_entities()
        for add, handle in plan.entries:
            add(handle)
        for waitable in plan.waitables:
            waitable.add_to_wait_set(wait_set)
        now = time.monotonic()
        self._polling_events = polling = now >= self._next_event_poll
        if polling:
            self._next_event_poll = now + self._event_poll_period_s
            for add, handle in plan.polled_entries:
                add(handle)
            for waitable in plan.events:
                waitable.add_to_wait_set(wait_set)
        elif plan.events or plan.polled_entries:
            # An event or a request comes in at the next poll at the latest: wait no longer
            # than that.
            until_poll = self._next_event_poll - now
            if timeout_sec is None or timeout_sec < 0 or timeout_sec > until_poll:
                timeout_sec = until_poll
        if self._wake_period_s > 0.0:
            # Let samples gather for up to a period, then take them all in one wake-up.
            pause = self._next_wake - now
            if timeout_sec is not None and timeout_sec >= 0:
                pause = min(pause, timeout_sec)
            if pause > 0.0:
                time.sleep(pause)
            self._next_wake = max(self._next_wake, now) + self._wake_period_s
            if timeout_sec is not None and timeout_sec >= 0:
                timeout_sec = max(0.0, timeout_sec - max(pause, 0.0))
        try:
            wait_set.wait(timeout_sec_to_nsec(timeout_sec))
            if self._is_shutdown:
                return
            if not self._context.ok():
                raise ExternalShutdownException()
            self._dispatch(plan, wait_set)
        except (RuntimeError, InvalidHandle):
            # A middleware call (a take, a timer call) that failed because the context is
            # going away is a shutdown; anything else is the error it says.
            self._raise_if_shutting_down()
            raise

    def spin_once_until_future_complete(self, future: Any,
                                        timeout_sec: float | TimeoutObject | None = None
                                        ) -> None:
        """As :meth:`spin_once` (``future`` is checked by the caller)."""
        if isinstance(timeout_sec, TimeoutObject):
            timeout_sec = float(timeout_sec.timeout)
        self.spin_once(timeout_sec)

    def spin_until_future_complete(self, future: Any, timeout_sec: float | None = None) -> None:
        """Run callbacks until ``future`` is done, or ``timeout_sec`` passes."""
        clock = self._clock
        limit = None
        if timeout_sec is not None and timeout_sec >= 0:
            limit = clock.now().nanoseconds + timeout_sec_to_nsec(timeout_sec)
        while self._context.ok() and not self._is_shutdown and not future.done():
            if limit is None:
                self.spin_once()
                continue
            remaining = limit - clock.now().nanoseconds
            if remaining <= 0:
                return
            self.spin_once(remaining * 1e-9)

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        """Stop, and let go of every entity held."""
        self._release()
        return super().shutdown(timeout_sec)

    # -- internals -------------------------------------------------------------------------
    def _release(self) -> None:
        plan, self._plan = self._plan, None
        if plan is not None:
            plan.release()

    def _run_tasks(self) -> None:
        with self._tasks_lock:
            tasks = [task for task, _, _ in self._tasks]
        for task in tasks:
            if not task.executing() and not task.done():
                task()
        with self._tasks_lock:
            self._tasks = [entry for entry in self._tasks
                           if not entry[0].done() and not entry[0].cancelled()]

    def _raise_if_shutting_down(self, grace_s: float = 0.2) -> None:
        """ExternalShutdownException if the context is shut down or is being shut down.

        rclpy's SIGINT handler shuts the contexts down from its own thread: a take that runs
        meanwhile fails with a RuntimeError while ``context.ok()`` may still say True for a
        moment, so the context gets ``grace_s`` to say it is going."""
        deadline = time.monotonic() + grace_s
        while True:
            if not self._context.ok() or self._is_shutdown:
                raise ExternalShutdownException()
            if time.monotonic() >= deadline:
                return
            time.sleep(0.005)

    def _call(self, callback: Any, *args: Any) -> Any:
        result = callback(*args)
        if inspect.iscoroutine(result):
            self.create_task(result)
            return None
        return result

    def _dispatch(self, plan: _Plan, wait_set: Any) -> None:
        rebuild = False
        for pointer in wait_set.get_ready_entities('guard_condition'):
            if pointer == plan.rebuild_pointer:
                rebuild = True
                continue
            guard = plan.guards.get(pointer)
            if guard is not None and guard.callback is not None:
                self._call(guard.callback)
        for pointer in wait_set.get_ready_entities('timer'):
            timer = plan.timers.get(pointer)
            if timer is not None and timer.handle.is_timer_ready():
                timer.handle.call_timer()
                self._call(timer.callback)
        for pointer in wait_set.get_ready_entities('subscription'):
            subscription = plan.subscriptions.get(pointer)
            if subscription is None:
                continue
            # Every message waiting, in order: one wake-up for a burst instead of one each.
            message_only = (subscription._callback_type
                            is Subscription.CallbackType.MessageOnly)
            for _ in range(self._burst_limit):
                taken = subscription.handle.take_message(subscription.msg_type,
                                                         subscription.raw)
                if taken is None:
                    break
                if message_only:
                    self._call(subscription.callback, taken[0])
                else:
                    self._call(subscription.callback, *taken)
        for pointer in (wait_set.get_ready_entities('service') if self._polling_events
                        else ()):
            service = plan.services.get(pointer)
            if service is None:
                continue
            request, header = service.handle.service_take_request(service.srv_type.Request)
            if header is not None:
                response = self._call(service.callback, request, service.srv_type.Response())
                if response is not None:
                    service.send_response(response, header)
        for pointer in wait_set.get_ready_entities('client'):
            client = plan.clients.get(pointer)
            if client is None:
                continue
            header, response = client.handle.take_response(client.srv_type.Response)
            if header is None:
                continue
            try:
                future = client.get_pending_request(header.request_id.sequence_number)
            except KeyError:
                continue        # the request was cancelled
            future._set_executor(self)
            future.set_result(response)
        for waitable in (plan.waitables + plan.events if self._polling_events
                         else plan.waitables):
            if waitable.is_ready(wait_set):
                execution = waitable.execute(waitable.take_data())
                if inspect.iscoroutine(execution):
                    try:
                        execution.send(None)
                    except StopIteration:
                        pass
                    else:
                        self.create_task(execution)
        if rebuild:
            self._release()


def spin(node: Any, executor: Executor | None = None) -> None:
    """``rclpy.spin`` in a :class:`StaticExecutor`: spin ``node`` until shutdown.

    Before spinning it freezes the garbage collector's view of every object that exists
    (``gc.freeze()``): a full collection of what the imports and the node made takes 20-60
    ms on this project's machine, a stall of dozens of samples, and frozen objects are never
    traversed again.
    """
    executor = executor if executor is not None else StaticExecutor(context=node.context)
    executor.add_node(node)
    gc.freeze()
    try:
        executor.spin()
    finally:
        executor.remove_node(node)
        executor.shutdown()


def spin_steps(node: Any, executor: Executor | None = None,
               prepare: Callable[[], Any] | None = None,
               done: Callable[[], bool] | None = None,
               finish: Callable[[], Any] | None = None) -> None:
    """A node with a loop of its own: call ``node.spin_step(executor)`` until the context
    shuts down or ``done()``, in ``executor`` (by default the one its ``executor``
    parameter names); ``prepare()`` (e.g. taking a real-time priority) runs once it is
    added, then ``gc.freeze()`` (see :func:`spin`); ``finish()`` runs after a ``done()``."""
    if executor is None:
        executor = make_executor(str(node.get_parameter('executor').value), node.context)
    executor.add_node(node)
    if prepare is not None:
        prepare()
    gc.freeze()
    try:
        while node.context.ok() and not (done is not None and done()):
            node.spin_step(executor)
        if done is not None and done() and finish is not None:
            finish()
    finally:
        executor.remove_node(node)
        executor.shutdown()


#: Executors a node can spin in (the ``executor`` parameter of the per-sample nodes):
#: 'static' (:class:`StaticExecutor`) and 'single' (rclpy's SingleThreadedExecutor). Not
#: offered: rclpy's EventsExecutor, which with the Jazzy wheels took no messages and spun at
#: 100 % CPU, and its MultiThreadedExecutor, with which the controller answered almost no
#: sample in real time (bench/bench_closed_loop_realtime.py, this project's 2-core machine).
#: rclpy's spin_once builds a new list of ready callbacks whenever its timeout differs from
#: the last call's and runs only the first; a node's own loop (spin_steps) passes a new
#: timeout each time, so under 'single' a callback that is always ready comes first every
#: time (tests/control/test_controller_node.py, _executor_for).
EXECUTOR_NAMES = ('static', 'single')


def executor_parameter() -> tuple[str, Any]:
    """``(default, descriptor)`` of the read-only ``executor`` parameter."""
    return ('static', text_descriptor(
        "Executor of the process: 'static' (beam_msgs_py.static_executor: a kept wait set, "
        "about half the CPU per sample) or 'single' (rclpy's SingleThreadedExecutor; in the "
        "own loop of the controller or the bridge it runs one ready callback per wake-up, "
        'and on a loaded machine the others can wait behind a busy one)',
        read_only=True))


def check_executor_name(name: str, wake_period_s: float = 0.0) -> str:
    """``name`` if it is one of :data:`EXECUTOR_NAMES` (and, with a ``wake_period_s``, the
    StaticExecutor), else ValueError naming the parameter."""
    one_of("parameter 'executor'", name, EXECUTOR_NAMES)
    if wake_period_s and name != 'static':
        raise ValueError(f"parameter 'wake_period_s' needs executor 'static', not {name!r}")
    return name


def make_executor(name: str, context: Context | None = None, wake_period_s: float = 0.0
                  ) -> Executor:
    """The executor called ``name`` (see :data:`EXECUTOR_NAMES`); ``wake_period_s`` is the
    StaticExecutor's (ValueError for another executor unless 0)."""
    check_executor_name(name, wake_period_s)
    if name == 'static':
        executor = StaticExecutor(context=context, wake_period_s=wake_period_s)
        missing = executor.missing_internals()
        if not missing:
            return executor
        executor.shutdown()
        warnings.warn(f"StaticExecutor: this rclpy lacks {missing}; using rclpy's "
                      'SingleThreadedExecutor', RuntimeWarning, stacklevel=2)
        return SingleThreadedExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_with_parameter(node: Any) -> None:
    """Spin ``node`` until shutdown in the executor its ``executor`` parameter names
    ('static' if it has none; with its ``wake_period_s`` if it has one), after
    ``gc.freeze()`` (see :func:`spin`)."""
    name = (str(node.get_parameter('executor').value) if node.has_parameter('executor')
            else 'static')
    wake = (float(node.get_parameter('wake_period_s').value)
            if node.has_parameter('wake_period_s') else 0.0)
    spin(node, make_executor(name, node.context, wake))
