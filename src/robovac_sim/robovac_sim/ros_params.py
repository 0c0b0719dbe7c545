"""Declare a node's parameters from one table, with descriptors, and validate them.

Every parameter has a description, a type and a check; a bad value stops the node at
start-up with a message naming the node, the parameter, the value and the rule,
instead of a traceback deep inside an algorithm.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.parameter import Parameter


class ParameterError(ValueError):
    """A parameter failed validation at start-up."""


_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
    list: ParameterType.PARAMETER_STRING_ARRAY,
}


@dataclass(frozen=True)
class Param:
    name: str
    default: Any
    description: str
    check: Callable[[Any], bool] | None = None
    rule: str = ''
    kind: type | None = None       # list defaults need the element type: list of str here
    read_only: bool = True

    @property
    def type_(self) -> type:
        return self.kind or type(self.default)


def positive(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v) and v > 0


def non_negative(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v) and v >= 0


def unit_interval(v) -> bool:
    return isinstance(v, (int, float)) and 0.0 <= v <= 1.0


def one_of(*choices) -> Callable[[Any], bool]:
    return lambda v: v in choices


def finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def run_node(factory, args=None, clean_errors: tuple = ()) -> None:
    """The Jazzy node idiom, with start-up errors reported as one clear line."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        rclpy.spin(node)
    except (ParameterError, *clean_errors) as err:
        raise SystemExit(f'{err}') from None
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():          # a Ctrl-C inside rclpy's message take surfaces as this
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def declare_parameters(node, table: list[Param]) -> dict:
    """Declare every parameter of ``table`` on ``node`` and return their validated values."""
    values = {}
    for p in table:
        descriptor = ParameterDescriptor(
            description=p.description + (f' ({p.rule})' if p.rule else ''),
            type=_TYPES[p.type_], read_only=p.read_only)
        default = p.default
        if p.type_ is list and not default:
            default = Parameter.Type.STRING_ARRAY   # rclpy cannot infer a type from []
        value = node.declare_parameter(p.name, default, descriptor).value
        if p.type_ is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if p.type_ is list:
            value = list(value or [])
        if p.check is not None and not p.check(value):
            raise ParameterError(
                f'{node.get_name()}: parameter {p.name!r} = {value!r} is invalid: '
                f'{p.rule or "check failed"}')
        values[p.name] = value
    return values
