"""The droplet-train schedule (hierarchy.schedule): the protocol's rules, once."""

import math

import numpy as np
import pytest

from dropswell.run.api import load_case
from hierarchy.schedule import train_schedule


@pytest.mark.parametrize("name", ["seed-disc", "seed-cylinder", "case-vi"])
def test_events_are_the_protocols_instants(name):
    case = load_case(name)
    schedule = train_schedule(case)
    train, run = case.train, case.run
    # arrivals k * period within the run, exactly the case's list
    expected = [t for t in train.arrival_times if t <= run.duration]
    assert schedule.arrivals.tolist() == expected
    # output times: the user's, the train's end (if within the run) and the run's end; unique and sorted
    outputs = sorted({*run.output_times, run.duration} | ({train.end_time} if train.end_time <= run.duration else set()))
    np.testing.assert_array_equal(schedule.output_times, outputs)
    events = schedule.event_times()
    assert np.all(np.diff(events) > 0) and events[-1] == run.duration
    assert set(expected) <= set(events.tolist()) and set(outputs) <= set(events.tolist())
    assert schedule.contact_end == (train.end_time if train.contact == "continuous" else math.inf)


def test_next_event_and_counting_are_robust_to_round_off():
    schedule = train_schedule(load_case("seed-cylinder"))  # period 17.6 s: k * period is not exact in binary
    t3 = schedule.arrivals[3]
    # a stepper that lands a few ulps short of an arrival has reached it
    assert schedule.arrivals_until(t3 * (1 - 1e-15)) == 4
    assert schedule.next_event(t3 * (1 - 1e-15)) == schedule.arrivals[4]
    assert schedule.next_event(0.0) == schedule.arrivals[1]
    assert schedule.next_event(schedule.t_end) == schedule.t_end
    # dispensed: one droplet per arrival at or before each time
    volume = schedule.dispensed_volume([0.0, t3, schedule.t_end])
    np.testing.assert_allclose(volume / schedule.droplet_volume, [1, 4, schedule.arrivals.size], rtol=0, atol=0)


def test_puddle_contact_has_no_fixed_wet_period_and_dropped_droplets_are_not_scheduled():
    case = load_case("seed-disc", **{"train.contact": "puddle", "run.duration": 100.0, "run.output_times": [50.0]})
    schedule = train_schedule(case)
    assert schedule.contact_end == math.inf and not schedule.wet_from_start()
    assert schedule.arrivals.tolist() == [15.0 * k for k in range(7)]  # 7 of 28 droplets land before 100 s
    assert schedule.sampled_train_end == 100.0
    np.testing.assert_array_equal(schedule.regime_sample_times(), [15.0 * k for k in range(1, 7)] + [100.0])
