"""Differentiator node: the Levant robust exact differentiator (3.3) of the measured tip.

Publishes x1_hat [m] and x2_hat [m/s] on ``/beam/estimation/differentiator/states``,
stamped with the stamp of the sample they answer.

Run: ``ros2 run beam_estimation differentiator --ros-args -p lipschitz_bound:=50.0`` or
``python -m beam_estimation.differentiator_node``.
"""

from __future__ import annotations

import sys
from typing import Any, Sequence

from beam_msgs_py import contracts
from beam_msgs_py.node_main import run_node
from beam_msgs_py.params import float_descriptor, text_descriptor
from beam_msgs_py.serialized_writer import bytes_publisher, joint_state_writer

from beam_estimation.differentiator import LevantDifferentiator, VARIANTS
from beam_estimation.estimator_node import EstimatorNode

PARAMETERS = {
    'lipschitz_bound': (50.0, float_descriptor(
        'Bound L on |d2y/dt2| of the tip [m/s^2]; sets alpha1 = 1.5 sqrt(L), '
        'alpha2 = 1.1 L', 1e-12, 1e12)),
    'alpha1': (0.0, float_descriptor('alpha1 [m^(1/2)/s]; 0 = 1.5 sqrt(L)', 0.0, 1e12)),
    'alpha2': (0.0, float_descriptor('alpha2 [m/s^2]; 0 = 1.1 L', 0.0, 1e12)),
    'variant': ('implicit', text_descriptor(
        "'implicit' (chattering-free backward-Euler step) or 'explicit' (Euler, as the "
        'thesis)')),
}


def make_differentiator(sample_period_s: float, values: dict[str, Any]) -> LevantDifferentiator:
    """The differentiator a node's parameter values describe."""
    if values['variant'] not in VARIANTS:
        raise ValueError(f"parameter 'variant': choose one of {list(VARIANTS)}, got "
                         f"{values['variant']!r}")
    return LevantDifferentiator(
        sample_period_s, float(values['lipschitz_bound']),
        alpha1=float(values['alpha1']) or None, alpha2=float(values['alpha2']) or None,
        variant=str(values['variant']))


class DifferentiatorNode(EstimatorNode):
    """Levant differentiator of the measured tip displacement."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('differentiator', PARAMETERS, **kwargs)
        self._pub = contracts.DIFFERENTIATOR_STATES.create_publisher(self)
        self._write = joint_state_writer(contracts.DIFFERENTIATOR_STATES)
        self._publish = bytes_publisher(self._pub, self._write)
        self.compile_kernels()
        self.subscribe_inputs()

    def make_algorithm(self, sample_period_s: float, values: dict[str, Any]) -> Any:
        """See :func:`make_differentiator`."""
        return make_differentiator(sample_period_s, values)

    def step_algorithm(self, y: float, u: float) -> Any:
        """The differentiator takes the tip only."""
        del u
        return self.algorithm.step(y)

    def publish_outputs(self, stamp_ns: int, outputs: Any) -> None:
        """x1_hat, x2_hat."""
        self._publish(self._write(stamp_ns, outputs))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run beam_estimation differentiator``."""
    return run_node(DifferentiatorNode, 'differentiator', args)


if __name__ == '__main__':
    sys.exit(main())
