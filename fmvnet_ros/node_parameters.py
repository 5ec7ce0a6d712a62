"""The node's parameters declared on an rclpy node: every parameter of :data:`PARAMETERS`, the
:data:`LIVE_PARAMETERS` writable and the others read-only, each descriptor saying which and why;
all validated at once with :meth:`NodeSettings.from_values`, and every change of a live one
checked with that same code, and by the running bring-up, before it is taken (a refused change
keeps the old value).
"""

from __future__ import annotations

import array
from collections.abc import Callable
from typing import Any, Protocol

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from fmvnet_core.runtime.labeller import StartupError
from fmvnet_core.runtime.parameters import PARAMETERS, SPECS, NodeSettings, ParameterSpec, ParameterValueError, check_value, descriptor_text


class LiveSettings(Protocol):
    """What takes a change of the live parameters: a node's bring-up (``bringup.Segmentation``)."""

    def check(self, settings: NodeSettings) -> None:
        """Raise :class:`ParameterValueError` for settings it cannot take."""

    def retune(self, settings: NodeSettings) -> None:
        """Take ``settings`` from the next scan on."""


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The parameter's descriptor: description (live, or read-only and why), range or choices."""
    result = ParameterDescriptor(description=descriptor_text(spec), read_only=not spec.live)
    if spec.choices is not None:
        result.additional_constraints = "one of: " + ", ".join(spec.choices)
    if spec.range is not None and isinstance(spec.default, int) and not isinstance(spec.default, bool):
        result.integer_range = [IntegerRange(from_value=int(spec.range[0]), to_value=int(spec.range[1]), step=1)]
    elif spec.range is not None:
        result.floating_point_range = [
            FloatingPointRange(from_value=float(spec.range[0]), to_value=float(spec.range[1]), step=0.0)
        ]
    return result


class NodeParameters:
    """The node's parameters, declared on ``node`` from :data:`PARAMETERS`.

    A value rclpy refuses to declare (a wrong type, outside the descriptor's range) is declared
    with its default instead and kept as the error :meth:`settings` raises, so that the plain
    node stops at start-up and a managed one fails ``configure``, naming the parameter either
    way. A change of a live parameter is checked against the node's ``current()`` bring-up
    (``check``: e.g. a class the loaded model lacks is refused) and taken by it (``retune``);
    while there is none (None), only validated.
    """

    def __init__(self, node: Node, current: Callable[[], LiveSettings | None]) -> None:
        self._node = node
        self._current = current
        self.errors: dict[str, str] = {}
        for spec in PARAMETERS:
            try:
                node.declare_parameter(spec.name, spec.default, descriptor(spec))
            except Exception as err:  # rclpy's InvalidParameterValue/TypeException name the value only
                self.errors[spec.name] = f"parameter {spec.name}: {err}"
                node.declare_parameter(spec.name, spec.default, descriptor(spec), ignore_override=True)
        # After the declarations: rclpy runs these callbacks for declarations too.
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._after_set)

    def values(self, overrides: bool = True) -> dict[str, Any]:
        """{name: value} of every parameter, and (``overrides``) of the overrides given for this
        node that are none of its parameters (a typo), for :meth:`NodeSettings.from_values` to judge."""
        values = {spec.name: self._node.get_parameter(spec.name).value for spec in PARAMETERS}
        if overrides:  # rclpy has no public list of the overrides given (-p, --params-file) for this node.
            for name, parameter in self._node._parameter_overrides.items():
                if not self._node.has_parameter(name):
                    values[name] = parameter.value
        return values

    def settings(self) -> NodeSettings:
        """Every parameter validated (:meth:`NodeSettings.from_values`), or :class:`StartupError`."""
        if self.errors:
            raise StartupError(next(iter(self.errors.values())))
        try:
            return NodeSettings.from_values(self.values(), self._node.get_logger().warning)
        except ParameterValueError as err:
            raise StartupError(str(err)) from err

    def diagnostics_period_s(self) -> float:
        """``diagnostics.period_s``; its default while its value is refused (the node reports why)."""
        spec = SPECS["diagnostics.period_s"]
        try:
            return float(check_value(spec, self._node.get_parameter(spec.name).value))
        except ParameterValueError:
            return float(spec.default)  # type: ignore[arg-type]  # the table's default is a float

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate a change with the start-up code; rclpy has refused read-only ones already."""
        changed = {p.name: p.value for p in parameters if p.name in SPECS}
        if not changed:
            return SetParametersResult(successful=True)
        values = self.values(overrides=False)
        values.update(changed)
        try:
            settings = NodeSettings.from_values(values, self._node.get_logger().warning)
            segmentation = self._current()
            if segmentation is not None:
                segmentation.check(settings)
        except ParameterValueError as err:
            self._node.get_logger().warning(f"refused: {err}; the old value stays")
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _after_set(self, parameters: list[Parameter]) -> None:
        changed = [p for p in parameters if p.name in SPECS]
        if not changed:
            return
        for parameter in changed:
            self.errors.pop(parameter.name, None)
        settings = NodeSettings.from_values(self.values(overrides=False), self._node.get_logger().warning)
        segmentation = self._current()
        if segmentation is not None:
            segmentation.retune(settings)
        self._node.get_logger().info(
            "parameter(s) set: " + ", ".join(f"{p.name} = {_shown(p.value)}" for p in changed) + " (from the next scan)")


def _shown(value: Any) -> str:
    return repr(list(value)) if isinstance(value, (list, tuple, array.array)) else repr(value)
