"""Rewrite the generated tables of README.md from the code (topics, plant parameters).

Run: ``.venv/bin/python scripts/update_readme_tables.py``. tests/test_readme.py and
tests/beam_msgs_py/test_contracts.py fail when the README and the code disagree.
"""

from __future__ import annotations

from pathlib import Path

from beam_control import controller_node, excitation_node
from beam_estimation import (
    differentiator_node,
    multi_mode_node,
    one_mode_node,
    unknown_dynamics_node,
)
from beam_estimation.estimator_node import COMMON_PARAMETERS
from beam_msgs_py.contracts import markdown_table
from beam_msgs_py.params import markdown_parameter_table
from beam_plant.plant_node import parameter_table

README = Path(__file__).resolve().parents[1] / 'README.md'
SECTIONS = {
    'topics': markdown_table,
    'plant-parameters': parameter_table,
    'estimator-common-parameters': lambda: markdown_parameter_table(COMMON_PARAMETERS),
    'differentiator-parameters': lambda: markdown_parameter_table(
        differentiator_node.PARAMETERS),
    'one-mode-parameters': lambda: markdown_parameter_table(one_mode_node.PARAMETERS),
    'multi-mode-parameters': lambda: markdown_parameter_table(multi_mode_node.PARAMETERS),
    'unknown-dynamics-parameters': lambda: markdown_parameter_table(
        unknown_dynamics_node.PARAMETERS),
    'controller-parameters': controller_node.parameter_table,
    'excitation-parameters': lambda: markdown_parameter_table(excitation_node.PARAMETERS),
}


def main() -> int:
    text = README.read_text()
    for name, make in SECTIONS.items():
        begin, end = f'<!-- {name}:begin -->', f'<!-- {name}:end -->'
        head, rest = text.split(begin, 1)
        _, tail = rest.split(end, 1)
        text = f'{head}{begin}\n{make()}\n{end}{tail}'
    README.write_text(text)
    print(f'updated {", ".join(SECTIONS)} in {README}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
