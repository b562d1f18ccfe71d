"""How many samples of loop delay the default controller tolerates (the link faults of a bench).

Each row runs the default plant (Galerkin, two modes, released from 0.01 m, 2 µm of tip
noise) with the controller's defaults for one law, offline (closed_loop.simulate_closed_loop),
with every command applied ``d`` samples after the sample it answers: the cRIO holds the last
command it took, so a datagram that arrives late (jitter) or not at all (loss, reordering)
delays the loop by whole samples. One way of 2 ms of jitter is up to 1.6 samples at 806 S/s;
both ways and the host's own time to answer add up to about 4 or 5. A loop through the
cRIO is 1 sample late at best: the answer to sample k is written at the tick of k + 1.

Each law runs twice: on the plant's tip sensor, and on the tip the bridge computes from the
gauge strain by (2.27) (:class:`GaugeTip`), which is what the controller sees on the bench
and over the virtual cRIO (the strain weighs the second mode more than the tip does).

"last s / free" is the tip RMS over the run's last second over the uncontrolled beam's over
the same samples (below 1: the loop still damps; above 1: worse than no control).

Each law also runs with the gains the ``hil_virtual_crio`` scenario gives the controller
for the gauge's tip (:data:`GAIN_SOURCES`).

Run: ``python -m beam_bringup.delay_margin_study`` (about 40 s); docs/control-design.md holds
its table (``scripts/generate_docs.py --only delay-margin``).
"""

from __future__ import annotations

from collections import deque
import dataclasses
from typing import Any

from beam_control.closed_loop import simulate_closed_loop
from beam_control.controller_parameters import parameter_defaults, settings_from_parameters
from beam_control.controllers import VibrationController
from beam_plant.plant import PlantConfig, PlantSample, PlantSimulation
from beam_plant.sensors import tip_from_strain
import numpy as np

RATE_HZ = 800.0
SAMPLES = 3200
DELAYS = (0, 1, 2, 3, 4, 5, 6)
"""Commands applied this many samples after the sample they answer."""
LAWS = ('pd', 'usde')
MEASUREMENTS = {'tip': 'tip sensor', 'gauge': 'from the gauge, (2.27)'}
"""The tip the controller is given: the plant's tip sensor, or :class:`GaugeTip`'s."""

GAIN_SOURCES = ('profile', 'hil_virtual_crio')
"""The controller's parameters: its defaults (the 'plant' profile), or those the
``hil_virtual_crio`` scenario gives it for the gauge's tip (:func:`gain_overrides`)."""
HEADER = ('| law | gains | tip | ' + ' | '.join(f'{d} samples' for d in DELAYS) + ' |\n'
          '|---|---|---|' + '---|' * len(DELAYS))
_NOT_GAINS = ('law', 'sample_rate_hz')


def gain_overrides(source: str) -> dict[str, Any]:
    """The controller parameters ``source`` (one of :data:`GAIN_SOURCES`) sets besides the
    law and the rate: none for 'profile', the scenario's for 'hil_virtual_crio'."""
    if source == 'profile':
        return {}
    from beam_bringup.run import find_scenario, load_scenario
    parameters = load_scenario(find_scenario(source))['processes']['controller']['parameters']
    return {k: v for k, v in parameters.items() if k not in _NOT_GAINS}


class DelayedPlant:
    """A plant whose ``advance`` applies the command given ``delay`` samples earlier (0 V
    before the first), as a cRIO that holds the last command it took."""

    def __init__(self, plant: PlantSimulation, delay: int) -> None:
        self.plant = plant
        self.queue: deque[float] = deque([0.0] * delay)

    def sample(self) -> Any:
        return self.plant.sample()

    def advance(self, command_v: float) -> Any:
        self.queue.append(command_v)
        return self.plant.advance(self.queue.popleft())


class GaugeTip:
    """A plant whose measured tip is (2.27) of its measured strain, the tip the bridge
    computes from the cRIO's bridge ratio; everything else is the plant's."""

    def __init__(self, plant: PlantSimulation) -> None:
        self.plant = plant
        self.setup = plant.config.beam.setup

    def sample(self) -> PlantSample:
        sample = self.plant.sample()
        measured = sample.measured.copy()
        measured[0] = float(tip_from_strain(measured[1], self.setup))
        return dataclasses.replace(sample, measured=measured)

    def advance(self, command_v: float) -> Any:
        return self.plant.advance(command_v)


def plant() -> PlantSimulation:
    """The default plant, released from 0.01 m."""
    return PlantSimulation(PlantConfig(tip_release_m=0.01, tip_noise_std_m=2e-6,
                                       noise_seed=3))


def last_second_rms(law: str | None, delay: int, measurement: str = 'tip',
                    gains: str = 'profile') -> float:
    """Tip RMS over the last second [m]; ``law`` None: no control (0 V); ``measurement``
    one of :data:`MEASUREMENTS`, ``gains`` one of :data:`GAIN_SOURCES`."""
    last = int(RATE_HZ)
    if law is None:
        _, true = plant().batch(np.zeros(SAMPLES))
        return float(np.sqrt(np.mean(np.square(true[-last:, 0]))))
    values = parameter_defaults()
    values.update(gain_overrides(gains), law=law)
    controller = VibrationController(1.0 / RATE_HZ, settings_from_parameters(values))
    seen: Any = plant() if measurement == 'tip' else GaugeTip(plant())
    run = simulate_closed_loop(DelayedPlant(seen, delay), controller, SAMPLES)
    return float(np.sqrt(np.mean(np.square(run.tip_true_m[-last:]))))


def ratios() -> dict[tuple[str, str, str], list[float]]:
    """(law, gains, measurement) -> last-second RMS over the uncontrolled beam's, per
    delay of :data:`DELAYS`."""
    free = last_second_rms(None, 0)
    return {(law, gains, seen): [last_second_rms(law, d, seen, gains) / free for d in DELAYS]
            for law in LAWS for gains in GAIN_SOURCES for seen in MEASUREMENTS}


def gains_label(source: str) -> str:
    """A table's name for ``source``: the parameters it sets."""
    overrides = gain_overrides(source)
    return source if not overrides else f'{source}: ' + ', '.join(
        f'{k} {v:g}' if isinstance(v, float) else f'{k} {v}' for k, v in overrides.items())


def markdown_table() -> str:
    """The ratios of :func:`ratios`, a markdown table."""
    labels = {source: gains_label(source) for source in GAIN_SOURCES}
    rows = [f'| {law} | {labels[gains]} | {MEASUREMENTS[seen]} | '
            + ' | '.join(f'{r:.2g}' for r in values) + ' |'
            for (law, gains, seen), values in ratios().items()]
    return '\n'.join([HEADER] + rows)


def main() -> None:
    """Print the table."""
    print(markdown_table())


if __name__ == '__main__':
    main()
