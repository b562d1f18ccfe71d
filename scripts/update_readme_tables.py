"""Rewrite the generated tables of README.md from the code (topics, plant parameters).

Run: ``.venv/bin/python scripts/update_readme_tables.py``. tests/test_readme.py and
tests/msgs/test_contracts.py fail when the README and the code disagree.
"""

from __future__ import annotations

from pathlib import Path

from beam_msgs_py.contracts import markdown_table
from beam_plant.plant_node import parameter_table

README = Path(__file__).resolve().parents[1] / 'README.md'
SECTIONS = {'topics': markdown_table, 'plant-parameters': parameter_table}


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
