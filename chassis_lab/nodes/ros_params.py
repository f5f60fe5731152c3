"""Declare a node's ROS parameters from its core schema and validate them with it."""
from rcl_interfaces.msg import ParameterDescriptor

from ..core.params import validate


def declare_and_validate(node, schema):
    """Declare every parameter of ``schema`` on ``node`` and return the validated values.

    Parameters are dynamically typed so that ``duration: 30`` is accepted for a float; the
    schema then checks type and range and raises ParameterError naming the parameter.
    """
    values = {}
    for p in schema:
        descriptor = ParameterDescriptor(description=f'{p.doc} ({p.accepted()})',
                                         dynamic_typing=True)
        values[p.name] = node.declare_parameter(p.name, p.default, descriptor).value
    return validate(schema, values, node.get_name())
