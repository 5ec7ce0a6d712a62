"""``fmvnet_lifecycle_node``: ``fmvnet_node`` as a managed (lifecycle) node, for stacks that bring
their nodes up in order (Nav2's lifecycle manager, launch's ``LifecycleNode``).

Same node name, topics, parameters and per-scan work as ``fmvnet_node`` (both are made of
:mod:`fmvnet_ros.bringup`); only when the work comes up differs:

- unconfigured (at start): parameters declared, no model loaded, ``/diagnostics`` says so;
- configure: every parameter validated, the model loaded and warmed up, the outputs created
  (lifecycle publishers). Any failure leaves it unconfigured: the transition fails, and the
  reason is in the log and in ``/diagnostics`` (an error) until a configure succeeds;
- activate: the outputs publish and the input is subscribed; deactivate: the input is
  unsubscribed (the scan in hand is published first), the model stays loaded;
- cleanup: the model, outputs and counters are freed; shutdown, from any state: the same, and
  the process exits with code 0 once finalized (as it does on SIGINT/SIGTERM, in any state).

The live parameters (:data:`fmvnet_core.runtime.parameters.LIVE_PARAMETERS`) can be set in any state: a
configured node checks them against its model and takes them from the next scan; an
unconfigured one keeps them for configure, which validates them with the rest.

A separate executable rather than ``-p lifecycle:=true``: rclpy reads a node's parameters only
into a node being constructed, and the node's class (``Node`` or ``LifecycleNode``) must be
chosen before that; launch's ``LifecycleNode`` and the lifecycle managers expect an executable
that is managed from its first moment, too.
"""

from __future__ import annotations

import sys
import traceback
from typing import Any

from lifecycle_msgs.msg import State
from rclpy._rclpy_pybind11 import RCLError  # type: ignore[import-not-found]  # public nowhere else
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from fmvnet_core.runtime.labeller import StartupError
from fmvnet_core.runtime.parameters import NODE_NAME
from fmvnet_ros.bringup import Segmentation, diagnostic_status, publish_diagnostics, run
from fmvnet_ros.node_parameters import NodeParameters

EXECUTABLE = "fmvnet_lifecycle_node"


class FmvnetLifecycleNode(LifecycleNode):
    """The managed segmentation node; see the module docstring. ``kwargs`` go to rclpy's
    ``LifecycleNode`` (a context, parameter overrides)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        # rclpy leaves Node.get_logger unannotated (untyped_calls_exclude does not reach a subclass's call).
        self._log: RcutilsLogger = self.get_logger()  # type: ignore[no-untyped-call]
        self._guard_change_state()
        self._segmentation: Segmentation | None = None
        self._problem: str | None = None  # why the last configure failed
        self._params = NodeParameters(self, lambda: self._segmentation)
        publish_diagnostics(self, self._params.diagnostics_period_s(),
                            lambda: diagnostic_status(self, self._segmentation, self.state, self._problem))
        self._log.info(f"{EXECUTABLE}: unconfigured; configure loads the model, activate subscribes")

    def _guard_change_state(self) -> None:
        """rclpy's change_state service raises (and so ends the process's spin) for a transition
        the current state does not have, e.g. activate while unconfigured: refuse it instead."""
        service = self._service_change_state
        change_state = service.callback

        def guarded(request: Any, response: Any) -> Any:
            try:
                return change_state(request, response)
            except RCLError as err:
                transition = request.transition.label or request.transition.id
                self._log.warning(f"transition {transition} refused in state {self.state}: {err}")
                response.success = False
                return response

        service.callback = guarded

    @property
    def state(self) -> str:
        """The lifecycle state's label (rclpy keeps it in its state machine only)."""
        return str(self._state_machine.current_state[1])

    # --- transitions ------------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            settings = self._params.settings()
            self._segmentation = Segmentation(self, settings, managed=True)
        except StartupError as err:
            return self._failed(str(err))
        except Exception:  # rclpy would turn it into an error transition and log nothing
            return self._failed(traceback.format_exc())
        self._problem = None
        self._log.info("configured: model loaded and warmed up; activate to take scans")
        return super().on_configure(state)

    def _failed(self, reason: str) -> TransitionCallbackReturn:
        self._problem = f"configure failed: {reason}"
        self._log.error(f"{self._problem}; still unconfigured")
        return TransitionCallbackReturn.FAILURE

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_activate(state)  # the lifecycle publishers first, then the input
        assert self._segmentation is not None  # rclpy activates configured nodes only
        self._segmentation.start()
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        assert self._segmentation is not None
        self._segmentation.pause()
        self._log.info("inactive: not taking scans; the model stays loaded")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        self._log.info("cleaned up: model freed; unconfigured")
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        self._log.info(f"shut down from {state.label}")
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return super().on_error(state)

    def _release(self) -> None:
        if self._segmentation is not None:
            self._segmentation.close()
            self._segmentation = None

    # --- the executable -------------------------------------------------------------------------

    @property
    def finished(self) -> bool:
        return bool(self._state_machine.current_state[0] == State.PRIMARY_STATE_FINALIZED)

    def close(self) -> None:
        """Shut down from whatever state the node is in (SIGINT, SIGTERM), unless finalized."""
        if not self.finished:
            self.trigger_shutdown()  # type: ignore[no-untyped-call]  # rclpy leaves it unannotated
        self._release()


def main(args: list[str] | None = None) -> int:
    """Entry point of the ``fmvnet_lifecycle_node`` executable: 0 once shut down (a shutdown
    transition, SIGINT or SIGTERM, from any state), 2 for ROS arguments rcl cannot parse."""
    return run(FmvnetLifecycleNode, EXECUTABLE, args)


if __name__ == "__main__":
    sys.exit(main())
