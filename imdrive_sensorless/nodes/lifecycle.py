"""
The drive nodes' lifecycle: managed nodes whose ``configure`` applies the structural settings.

Each of plant, estimator and controller is an ``rclpy.lifecycle`` node. Its structural
parameters (scenario, kind, mode, period, ...) are declared at construction and may be set
while the node is *unconfigured*; ``configure`` builds the core from them, declares the live
parameters with the defaults of that design (params files and ``-p`` apply again) and creates
the topics, services and timers; ``cleanup`` destroys all of that again. ``activate`` starts
the node's part of the loop, ``deactivate`` stops it; what that means is the node's
(:meth:`DriveNode.on_activate` docs). With ``autostart`` (the default) the node configures
and activates itself at start, so ``ros2 run`` behaves like a plain node.
"""

from __future__ import annotations

from typing import Any, Sequence

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy._rclpy_pybind11 import RCLError
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter

from . import local_bus
from .messaging import flush_blocks
from .params import checked, declare_params, ParamValidator
from ..core.param_specs import live, ParamSpec, structural, with_defaults

__all__ = ['DriveNode']

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE


class DriveNode(LifecycleNode):
    """
    A managed drive node: structural parameters, live parameters, the transitions.

    A subclass sets ``TABLE`` (its ``core.param_specs`` table) and implements
    ``check_structural(values)`` (raise ``ValueError`` naming what is wrong),
    ``build(values)`` (the core and the entities, at configure; it calls
    :meth:`declare_live` with the configuration the live defaults come from, and gets the
    ``live_config`` of the declared values),
    ``live_config(values)`` (the core configuration of the live values, raising
    ``ValueError``), ``activate()``, ``deactivate()`` and ``release()`` (what ``build`` made
    that is not a publisher, subscription, timer, service or client).
    """

    TABLE: Sequence[ParamSpec] = ()

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare_parameter('autostart', True, ParameterDescriptor(
            description='Configure and activate at start (false: stay unconfigured until '
                        '`ros2 lifecycle set` configures it)', read_only=True))
        self.structural = declare_params(self, structural(self.TABLE), settable=True)
        self.check_structural(dict(self.structural))          # a bad params file fails here
        self.add_on_set_parameters_callback(self._validate_structural)
        self.add_post_set_parameters_callback(self._commit_structural)
        self.configured = False
        self.active = False
        self.done = False
        self.tap = None             # an in-process view of the loop (live.stack_view), or None
        self.run = None             # what build made (the node's dataclass), None unconfigured
        self.params: ParamValidator | None = None
        self._live_names: list[str] = []
        self._before: dict[str, set] = {}
        self._failure: Exception | None = None
        self._guard_change_state()

    def _guard_change_state(self) -> None:
        """
        Answer a ``ChangeState`` request the current state has no transition for with failure.

        rclpy 7.1.6's service callback calls ``trigger_transition_by_id`` unguarded: an id the
        current state does not have (the empty request, ``activate`` while active, 99, 255)
        raises ``RCLError`` "Transition is not registered" out of the executor and ends the
        process. ``ros2 lifecycle set`` refuses such an id client-side; a raw service call or
        any other participant does not. The request is checked against the transitions the
        state machine offers now; an unknown one is answered ``success: false``, logged, and
        the node carries on. A raise further in (the state machine's own) is answered alike.
        """
        service = getattr(self, '_service_change_state', None)
        if service is None:                                  # no communication interface
            return
        inner = service.callback
        machine = self._state_machine

        def change_state(request, response):
            t = request.transition
            offered = {tid: label for tid, label, *_ in machine.available_transitions}
            state = machine.current_state[1]
            if t.label:
                known = t.label in offered.values()
            else:
                known = t.id in offered
            if not known:
                asked = f"label '{t.label}'" if t.label else f'id {t.id}'
                self.get_logger().warn(
                    f'change_state refused: {state} has no transition {asked} (it has '
                    f'{", ".join(f"{i} {n}" for i, n in sorted(offered.items()))})')
                response.success = False
                return response
            try:
                return inner(request, response)
            except RCLError as err:
                self.get_logger().error(f'change_state {t.id} {t.label!r} failed: {err}')
                response.success = False
                return response

        service.callback = change_state

    @property
    def parameter_names(self) -> set[str]:
        """Every name this node takes (the live ones also while unconfigured)."""
        return {s.name for s in self.TABLE} | {'autostart'} | set(self._parameters)

    # -- structural parameters ------------------------------------------------------------
    def _validate_structural(self, params: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in params if p.name in self.structural}
        if not changes:
            return SetParametersResult(successful=True)
        if self.configured:
            name = sorted(changes)[0]
            fqn = self.get_fully_qualified_name()
            return SetParametersResult(successful=False, reason=(
                f'{name} is structural: set it while {fqn} is unconfigured (ros2 lifecycle '
                f'set {fqn} deactivate, then cleanup); configure applies it'))
        return checked(changes, lambda c: self.check_structural({**self.structural, **c}))

    def _commit_structural(self, params: list[Parameter]) -> None:
        for p in params:
            if p.name in self.structural:
                self.structural[p.name] = p.value

    # -- live parameters --------------------------------------------------------------------
    def declare_live(self, base: Any) -> Any:
        """
        Declare the live parameters with ``base``'s defaults; return ``live_config`` of them.

        A bad value (of a params file, ``-p``) raises, naming it: configure fails.
        """
        specs = with_defaults(live(self.TABLE), base)
        values = {}
        for spec in specs:                      # one by one: a failure undeclares what was made
            values.update(declare_params(self, [spec]))
            self._live_names.append(spec.name)
        config = self.live_config(values)
        self.params = ParamValidator(self, specs, values, self.live_config)
        return config

    def _undeclare_live(self) -> None:
        if self.params is not None:
            self.params.close()
            self.params = None
        for name in self._live_names:
            if self.has_parameter(name):
                self.undeclare_parameter(name)
        self._live_names = []

    def destroy_node(self) -> None:
        """Send the pending blocks (what a recorder has not had yet), then destroy the node."""
        if getattr(self, 'run', None) is not None:
            flush_blocks(self.run)
        super().destroy_node()

    # -- entities ---------------------------------------------------------------------------
    def _entities(self) -> dict[str, set]:
        return {'publisher': set(self.publishers), 'subscription': set(self.subscriptions),
                'timer': set(self.timers), 'service': set(self.services),
                'client': set(self.clients)}

    def _teardown(self) -> None:
        """Destroy what ``configure`` made (``release``, entities, live parameters)."""
        self.active = False
        if self.run is not None:
            flush_blocks(self.run)
        self.release()
        bus = local_bus.bus_of(self.context)
        if bus is not None:
            bus.forget(self)
        if self._before:
            now = self._entities()
            for kind, before in self._before.items():
                for entity in now[kind] - before:
                    getattr(self, f'destroy_{kind}')(entity)
            self._before = {}
        self._undeclare_live()
        self.run = None
        self.configured = False

    # -- transitions ------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build the core and the entities from the structural parameters (then inactive)."""
        self._before = self._entities()
        try:
            self.build(dict(self.structural))
        except Exception as err:  # noqa: B902 - any failure leaves the node unconfigured
            self._failure = err
            self.get_logger().error(f'configure failed: {err}')
            self._teardown()
            return FAILURE
        self.configured = True
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start this node's part of the loop."""
        self.activate()
        self.active = True
        self.get_logger().info('active')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop this node's part of the loop (the entities stay)."""
        self.active = False
        self.deactivate()
        self.get_logger().info('inactive')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy what configure made: back to unconfigured."""
        self._teardown()
        self.get_logger().info('unconfigured: structural parameters may be set')
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Finalize: stop, destroy what configure made, end the process's spin."""
        if self.active:
            self.active = False
            self.deactivate()
        self._teardown()
        self.done = True
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy what configure made after a transition raised: back to unconfigured."""
        self._teardown()
        return SUCCESS

    def autostart(self) -> None:
        """
        Configure and activate when the ``autostart`` parameter says so (the default).

        Raise ``ValueError`` with the reason when configure fails (the process then exits
        with status 2, as a plain node with a bad parameter would).
        """
        if not self.get_parameter('autostart').value:
            fqn = self.get_fully_qualified_name()
            self.get_logger().info(f'unconfigured (autostart:=false): ros2 lifecycle set {fqn} '
                                   f'configure, then activate')
            return
        if self.trigger_configure() != SUCCESS:
            raise self._failure or ValueError(f'{self.get_fully_qualified_name()}: configure '
                                              f'failed')
        self.trigger_activate()

    # -- what a subclass provides -----------------------------------------------------------
    def check_structural(self, values: dict[str, Any]) -> None:
        """Raise ``ValueError`` when the structural values cannot make a node."""

    def build(self, values: dict[str, Any]) -> None:
        """Build the core and create the entities (at configure); the state goes in ``run``."""
        raise NotImplementedError

    def live_config(self, values: dict[str, Any]) -> Any:
        """Return the core configuration of the live values (raise ``ValueError``)."""
        return dict(values)

    def activate(self) -> None:
        """Start this node's part of the loop."""

    def deactivate(self) -> None:
        """Stop this node's part of the loop."""

    def release(self) -> None:
        """Release what ``build`` made besides the node's entities."""
