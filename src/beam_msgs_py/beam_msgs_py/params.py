"""Parameter descriptors with units and ranges, shared by every node, and their docs table.

Each node keeps a ``PARAMETERS`` mapping ``name -> (default, ParameterDescriptor)``, declares
it in ``__init__`` and documents it with :func:`markdown_parameter_table`.
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

ParameterSpecs = dict[str, tuple[Any, ParameterDescriptor]]


def float_descriptor(description: str, low: float, high: float, read_only: bool = False
                     ) -> ParameterDescriptor:
    """A double parameter with a closed range [low, high]."""
    return ParameterDescriptor(
        description=description, read_only=read_only,
        floating_point_range=[FloatingPointRange(from_value=low, to_value=high, step=0.0)])


def int_descriptor(description: str, low: int, high: int, read_only: bool = False
                   ) -> ParameterDescriptor:
    """An integer parameter with a closed range [low, high]."""
    return ParameterDescriptor(
        description=description, read_only=read_only,
        integer_range=[IntegerRange(from_value=low, to_value=high, step=1)])


def text_descriptor(description: str, read_only: bool = False) -> ParameterDescriptor:
    """A string or boolean parameter (its choices are checked by the node)."""
    return ParameterDescriptor(description=description, read_only=read_only)


def markdown_parameter_table(parameters: ParameterSpecs) -> str:
    """The table of a node's parameters, for the docs (docs/parameters.md)."""
    lines = ['| parameter | default | range | runtime | meaning |', '|---|---|---|---|---|']
    for name, (default, descriptor) in parameters.items():
        span = ''
        if descriptor.floating_point_range:
            bounds = descriptor.floating_point_range[0]
            span = f'{bounds.from_value:g} .. {bounds.to_value:g}'
        elif descriptor.integer_range:
            bounds = descriptor.integer_range[0]
            span = f'{bounds.from_value} .. {bounds.to_value}'
        shown = f'{default:.6g}' if isinstance(default, float) else repr(default)
        runtime = 'no' if descriptor.read_only else 'yes'
        lines.append(f'| `{name}` | `{shown}` | {span} | {runtime} | {descriptor.description} |')
    return '\n'.join(lines)
