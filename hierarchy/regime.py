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

from collections.abc import Sequence

import numpy as np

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
    arrivals = np.asarray(arrivals, dtype=float)
    bounds = np.append(arrivals[1:], float(train_end))
    if len(spreads_before_next) != bounds.size:
        raise ValueError(f"{len(spreads_before_next)} spreads for {bounds.size} intervals between arrivals")
    emptied_at = np.sort(np.asarray(emptied_at, dtype=float))
    # absorbed before the next: an emptying instant in (t_k, t_next] (sorted search: 1e5 droplets in ms)
    absorbed = (np.searchsorted(emptied_at, bounds, side="right")
                - np.searchsorted(emptied_at, arrivals, side="right")) > 0
    relative = np.asarray(spreads_before_next, dtype=float) / quantum
    if not np.any(emptied_at < train_end):
        regime = "flooding"
    elif np.all(absorbed) and np.all(relative <= uniform_fraction):  # NaN compares False: not uniform
        regime = "quantized"
    else:
        regime = "matched"
    finite = relative[~np.isnan(relative)]
    return regime, {
        "droplets_absorbed_before_next": int(np.count_nonzero(absorbed)),
        "droplets": int(arrivals.size),
        "max_spread_before_next_over_quantum": float(finite.max()) if finite.size else float("nan"),
        "uniform_fraction": uniform_fraction,
        "quantum_J": quantum,
    }
