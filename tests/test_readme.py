"""The README's generated sections match the code."""

from __future__ import annotations

from pathlib import Path

from beam_plant.plant_node import parameter_table, PARAMETERS

README = Path(__file__).resolve().parents[1] / 'README.md'


def section(name: str) -> str:
    text = README.read_text()
    begin, end = f'<!-- {name}:begin -->', f'<!-- {name}:end -->'
    assert begin in text and end in text, f'README lacks the {name} markers'
    return text.split(begin, 1)[1].split(end, 1)[0].strip()


def test_plant_parameter_table_matches_the_node() -> None:
    assert section('plant-parameters') == parameter_table(), (
        'README plant parameter table is stale: run scripts/update_readme_tables.py')
    for name in PARAMETERS:
        assert f'`{name}`' in section('plant-parameters')


def test_estimator_parameter_tables_match_the_nodes() -> None:
    import importlib.util
    from pathlib import Path as _Path

    script = _Path(__file__).resolve().parents[1] / 'scripts' / 'update_readme_tables.py'
    spec = importlib.util.spec_from_file_location('update_readme_tables', script)
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    for name, make in module.SECTIONS.items():
        assert section(name) == make(), (
            f'README {name} table is stale: run scripts/update_readme_tables.py')


def test_readme_names_the_two_commands_and_every_executable() -> None:
    text = README.read_text()
    for needle in ('make demo', 'make test', 'ros2 run beam_plant plant',
                   'python -m beam_plant.plant_node', 'null_controller', 'colcon build'):
        assert needle in text
