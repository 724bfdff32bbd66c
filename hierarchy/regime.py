"""The temporal regime a simulation showed: one rule for every model
(docs/theory.md, "Temporal regimes"; level 0 predicts it, the models observe it).

* ``flooding``: the puddle never empties during the train ``[0, count * period)``;
* ``quantized``: every droplet is absorbed before the next lands (the last one
  before the train ends) and, at each of those instants, the swelling is nearly
  uniform: ``max J - min J <= UNIFORM_FRACTION * dJ``, with ``dJ`` one droplet's
  quantum (the rise of the mean ``J`` that one droplet gives the model's domain);
* ``matched`` otherwise.

For ``continuous`` and ``bath`` contact the reported puddle, dispensed minus
absorbed, plays the role of the puddle volume. The models supply the arrival
times, the instants the puddle emptied, the spread ``max J - min J`` just
before each next arrival (and at the train end), and their quantum.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

# "nearly uniform": spread below this fraction of one droplet's quantum
UNIFORM_FRACTION = 0.1


def droplet_quantum(droplet_volume: float, reference_swelling: float, reference_volume: float) -> float:
    """``dJ = V_d J0 / V_ref``: the rise of the mean swelling ratio when one
    droplet is spread over a domain of reference volume ``V_ref``."""
    return droplet_volume * reference_swelling / reference_volume


def simulated_regime(arrivals: Sequence[float], train_end: float, emptied_at: Sequence[float],
                     spreads_before_next: Sequence[float], quantum: float,
                     uniform_fraction: float = UNIFORM_FRACTION) -> tuple[str, dict]:
    """Regime and the numbers behind it.

    ``arrivals``: the droplets that landed within the run (s); ``train_end``:
    ``min(count * period, duration)``; ``emptied_at``: the instants the puddle
    emptied; ``spreads_before_next[k]``: ``max J - min J`` just before droplet
    ``k + 1`` lands (the last entry: at the train end), NaN where unknown.
    """
    arrivals = [float(t) for t in arrivals]
    bounds = arrivals[1:] + [float(train_end)]
    if len(spreads_before_next) != len(bounds):
        raise ValueError(f"{len(spreads_before_next)} spreads for {len(bounds)} intervals between arrivals")
    emptied_at = [float(t) for t in emptied_at]
    absorbed = [any(t_k < t <= t_next for t in emptied_at) for t_k, t_next in zip(arrivals, bounds)]
    relative = [float(s) / quantum for s in spreads_before_next]
    if not any(t < train_end for t in emptied_at):
        regime = "flooding"
    elif all(absorbed) and all(s <= uniform_fraction for s in relative):  # NaN compares False: not uniform
        regime = "quantized"
    else:
        regime = "matched"
    finite = [s for s in relative if not math.isnan(s)]
    return regime, {
        "droplets_absorbed_before_next": int(sum(absorbed)),
        "droplets": len(arrivals),
        "max_spread_before_next_over_quantum": max(finite) if finite else float("nan"),
        "uniform_fraction": uniform_fraction,
        "quantum_J": quantum,
    }
