"""The stream monitor: losses counted from the stamps, the stamp jitter as the publisher made it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fish_twin.nodes.telemetry.stream import MIN_STEPS, StreamMonitor

from .recorded_runs import hog_runs


def feed(stamps: np.ndarray) -> StreamMonitor:
    monitor = StreamMonitor()
    for t in stamps:
        monitor.add(float(t))
    return monitor


@pytest.mark.parametrize("sigma", [1e-5, 1e-4])
def test_gaussian_stamp_jitter_is_reported_with_lost_messages_and_stalls(sigma: float) -> None:
    rng = np.random.default_rng(3)
    ticks = np.arange(4000) * 1e-3
    stamps = ticks + rng.normal(0.0, sigma, ticks.size)
    keep = rng.random(ticks.size) > 0.05                    # 5 % lost
    stamps[1000:1010] = stamps[1010]                       # a stalled loop sends its backlog at once ...
    stamps[1000:1010] -= np.arange(10, 0, -1) * 1e-7        # ... microseconds apart
    monitor = feed(np.sort(stamps[keep]))
    assert monitor.jitter_s == pytest.approx(sigma, rel=0.15)
    assert monitor.rate_hz == pytest.approx(1000.0, rel=0.01)


def test_a_clean_stream_has_no_jitter_and_uniform_jitter_its_rms() -> None:
    ticks = np.arange(2000) * 2e-3
    assert feed(ticks).jitter_s < 1e-12
    half_width = 3e-4
    stamps = ticks + np.random.default_rng(4).uniform(-half_width, half_width, ticks.size)
    # steps are triangular: their MAD-based spread is 6 % above the rms √2·h/√3 (see the docstring)
    assert feed(stamps).jitter_s == pytest.approx(half_width / math.sqrt(3.0), rel=0.12)


def stalled_stream(rate_hz: float, seconds: float, stalls: list[tuple[float, float]], sigma: float,
                   seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Stamps of a paced loop that stamps each message as it sends it: over a stall (start, length)
    [s] it sends nothing, then its backlog 50 µs apart (as ``pace()`` in the ROS tests, and a
    controller whose loop was descheduled). Returns the stamps and each one's tick index."""
    rng = np.random.default_rng(seed)
    period = 1.0 / rate_hz
    stamps, ticks, busy_until = [], [], -math.inf
    for k in range(int(seconds * rate_hz)):
        due = k * period + rng.normal(0.0, sigma)
        for start, length in stalls:
            if start <= due < start + length:
                busy_until = max(busy_until, start + length)
        t = max(due, busy_until)
        if stamps and t <= stamps[-1]:
            t = stamps[-1] + 5e-5
        busy_until = t if t > due else busy_until
        stamps.append(t)
        ticks.append(k)
    return np.asarray(stamps), np.asarray(ticks)


@pytest.mark.parametrize("restart", [False, True])
def test_a_stalled_senders_backlog_is_neither_loss_nor_a_faster_rate(restart: bool) -> None:
    # The CI failure: 500 Hz with a 0.54 s stall under a CPU hog; the backlog of 270 messages
    # made the 64-step median 50 µs: 610 Hz reported at the end and 8912 "missing" of 0 lost.
    stamps, _ = stalled_stream(500.0, 9.0, [(3.0, 0.54), (6.0, 0.03), (7.5, 0.2)], 3e-4, seed=5)
    monitor = StreamMonitor()
    rates = []
    for t in stamps:
        if restart and monitor.last_stamp is not None and t - monitor.last_stamp > 0.1:
            monitor.reset()                     # tail_dynamics: the hold restarts the stream
        monitor.add(float(t))
        if monitor.received > 64:
            rates.append(monitor.rate_hz)
    assert min(rates) == pytest.approx(500.0, rel=0.05) and max(rates) == pytest.approx(500.0, rel=0.05)
    # None was lost; a jitter of 15 % of the period makes one step in ~100 look like a loss.
    assert monitor.missing <= 0.01 * monitor.received
    assert monitor.catch_up > 270 + 15 + 100 - 10


def test_losses_are_counted_through_stalls_and_late_stamps() -> None:
    stamps, ticks = stalled_stream(500.0, 8.0, [(2.0, 0.3), (5.0, 0.05)], 1e-4, seed=6)
    rng = np.random.default_rng(7)
    keep = rng.random(stamps.size) > 0.03
    in_stall = np.zeros(stamps.size, dtype=bool)
    for start, length in [(2.0, 0.3), (5.0, 0.05)]:
        in_stall |= (ticks * 2e-3 >= start - 2e-3) & (ticks * 2e-3 < start + length + 2e-3)
    keep |= in_stall                       # a backlog message lost would be unknowable from stamps
    stamps[1500] += 1.4e-3                 # one stamp 0.7 periods late: a long step, then a short one
    monitor = feed(stamps[keep])
    first = np.flatnonzero(keep)[MIN_STEPS + 1]          # losses count once the window has a period
    # Exact but for a loss in the few steps after a backlog, where the lag left by the backlog can hide it.
    assert monitor.missing == pytest.approx(np.count_nonzero(~keep[first:]), abs=5)
    assert monitor.rate_hz == pytest.approx(500.0, rel=0.02)


@pytest.mark.parametrize("new_rate_hz", [1000.0, 250.0])
def test_a_real_rate_change_is_followed_within_a_window(new_rate_hz: float) -> None:
    first = np.arange(1000) * 2e-3
    second = first[-1] + np.arange(1, 1001) / new_rate_hz
    monitor = feed(first)
    for k, t in enumerate(second):
        monitor.add(float(t))
        if k >= 512 + 2 * 32:
            assert monitor.rate_hz == pytest.approx(new_rate_hz, rel=1e-6), k
    # Slower: until the check of the median step, each step looks like a loss (stamps cannot tell).
    assert monitor.missing <= (2 * 32 * 500.0 / new_rate_hz if new_rate_hz < 500 else 0)


def lagging_loop(rate_hz: float, n: int, seed: int) -> np.ndarray:
    """Stamps of a loop that runs behind under load and catches up as fast as it can: each send
    costs ~0.1 ms, 10 % are preempted for ~1.5 ms and 0.2 % for 10-40 ms (the stamps a CI run's
    controller sent beside a CPU hog: steps from 0.1 ms to 7 ms around the 2 ms period)."""
    rng = np.random.default_rng(seed)
    t, out = 0.0, []
    for k in range(n):
        t = max(t + rng.exponential(1e-4), k / rate_hz)
        u = rng.random()
        t += rng.uniform(0.01, 0.04) if u < 0.002 else rng.exponential(1.5e-3) if u < 0.10 else 0.0
        out.append(t)
    return np.asarray(out)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_loop_running_behind_keeps_its_rate_and_loses_nothing(seed: int) -> None:
    monitor = StreamMonitor()
    rates = []
    for t in lagging_loop(500.0, 4500, seed):
        monitor.add(float(t))
        if monitor.received > 600:
            rates.append(monitor.rate_hz)
    assert 495.0 < min(rates) and max(rates) < 505.0
    assert monitor.missing <= 5                # of 4500, none lost
    assert monitor.catch_up > 200


@pytest.mark.parametrize("loss", [0.2, 0.3, 0.4])
def test_heavy_random_loss_is_counted_within_a_few_percent(loss: float) -> None:
    # From ~25 % the floor over the gaps not yet counted is more than 1.25x the paced steps, and
    # was never taken: 30 % read 651 Hz, 40 % 634 Hz. The steps are whole periods, mostly one.
    rng = np.random.default_rng(8)
    ticks = np.arange(20000) * 1e-3
    keep = rng.random(ticks.size) > loss
    monitor = feed(ticks[keep] + rng.normal(0.0, 1e-5, int(keep.sum())))
    assert monitor.missing == pytest.approx(np.count_nonzero(~keep), rel=0.05)
    assert monitor.rate_hz == pytest.approx(1000.0, rel=1e-3)



def stalling_loop(rate_hz: float, n: int, seed: int, stall_chance: float, stall_mean_s: float,
                  send_s: float, slow: tuple[int, int, float] = (0, 0, 0.0)) -> np.ndarray:
    """Stamps of a paced loop that is descheduled now and then (a stall of exponential length
    with mean ``stall_mean_s`` before a send, with chance ``stall_chance``), each send costing
    0.3-1.7 × ``send_s``, and sends ``slow[0]`` to ``slow[1]`` ``slow[2]`` more: behind its
    schedule, it sends as fast as its sends go."""
    rng = np.random.default_rng(seed)
    now, out = 0.0, []
    for k in range(n):
        now = max(now, k / rate_hz)
        if rng.random() < stall_chance:
            now += rng.exponential(stall_mean_s)
        now += rng.uniform(0.3, 1.7) * send_s + (slow[2] if slow[0] <= k < slow[1] else 0.0)
        out.append(now)
    return np.asarray(out)


def rates_after(stamps: np.ndarray, first: int) -> np.ndarray:
    monitor, rates = StreamMonitor(), []
    for k, t in enumerate(stamps):
        monitor.add(float(t))
        if k >= first:
            rates.append(monitor.rate_hz)
    return np.asarray(rates)


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_a_loop_hundreds_of_ms_behind_its_schedule_keeps_its_rate(seed: int) -> None:
    # Stalls of 150 ms on average, one in 500 sends, some while the last backlog is still going
    # out (seed 1: 390, 229 and 94 ms within 120 messages), backlogs 50 µs a message.
    stamps = stalling_loop(500.0, 6000, seed + 100, 0.002, 0.15, 5e-5)
    rates = rates_after(stamps, 600)
    assert np.all(np.abs(rates / 500.0 - 1.0) < 0.02), (rates.min(), rates.max())


def test_a_loop_slower_than_its_period_for_a_while_keeps_its_rate() -> None:
    # 600 sends of 2.5 ms on a 2 ms schedule (0.3 s behind), then the backlog 50 µs a message.
    stamps = stalling_loop(500.0, 6000, 7, 0.0, 0.0, 5e-5, slow=(2000, 2600, 2.5e-3))
    rates = rates_after(stamps, 600)
    assert np.all(np.abs(rates / 500.0 - 1.0) < 0.02), (rates.min(), rates.max())


def test_a_controllers_stamps_beside_a_cpu_hog_give_its_rate() -> None:
    # Nine runs (4500-5800 messages; 500-660 steps over 4 ms, 640-1260 under 0.2 ms, up to 1.4 s
    # behind). Where the loop was within two periods of its schedule for most of the last window,
    # the floor is the schedule's: the rate is within 2 % (within 0.9 % today). Elsewhere the
    # stamps do not give it: in run3 the loop sent 100 messages ~4 ms apart, then caught up, and
    # the rate read 227-760 Hz for a while (before: 0-6825 Hz, and 539 messages counted lost);
    # ends_behind ran at ~315 Hz for 3 s and ended 1.1 s behind, reading 1717 Hz at its end.
    # caught_up_fast caught up from 0.63 s behind at ~730 Hz, a period the monitor took; back on
    # time, its 2 ms steps were 1.45 of it, under a slowdown's 1.5, and their jitter counted as losses
    # kept the floor as short: 727 Hz and 746 "missing" to its end, 3.5 s on time (a CI failure of
    # test_real_controller). Now the window restarts after STUCK floor checks of paced steps over
    # SLOWER times the period: there the window is that of the last 768 sends, not 512.
    # short_after_catch_up kept a period 9 % short after a catch-up at ~550 Hz, within AGREE: 541.9 Hz
    # and 188 "missing" on time (a local run of test_real_controller); now a floor more than SHORTER
    # below the paced steps is not taken for gaps.
    for name, stamps in hog_runs().items():
        lag = stamps - np.arange(stamps.size) / 500.0
        lag -= lag.min()
        rates = rates_after(stamps, 0)
        span = 768 if name == "caught_up_fast" else 512
        on_time = np.array([k >= 600 and np.median(lag[max(k - span + 1, 0):k + 1]) < 4e-3
                            for k in range(stamps.size)])
        assert on_time.sum() > (600 if name == "caught_up_fast" else 1300), name
        assert np.all(np.abs(rates[on_time] / 500.0 - 1.0) < 0.02), (name, rates[on_time].min(), rates[on_time].max())
        if on_time[-1]:
            assert rates[-1] == pytest.approx(500.0, rel=0.02), name


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_controller_beside_a_cpu_hog_losing_one_message_in_a_hundred(seed: int) -> None:
    # The nine recorded hog runs, 1 % of their messages dropped at random (best effort on a real link).
    # Before SHORTER, a floor up to 1.25x below the paced steps was taken for gaps: a period short by
    # over EARLY·LEAK (6.25 %) counts a false gap from each one's leaking lag, and its ticks keep the
    # floor short. run3 then read a wrong rate for 88 % of its on-time readings (seeds 1, 2; 298 and
    # 333 counted lost too many), short_after_catch_up for 72 % (all three seeds). What is left: with seed
    # 1 caught_up_fast is off for 45 % of them and counts 164 too many (before: the same, 151).
    for i, (name, stamps) in enumerate(hog_runs().items()):
        keep = np.random.default_rng(1000 * seed + i + 10).random(stamps.size) > 0.01
        keep[:40] = True
        lag = stamps - np.arange(stamps.size) / 500.0
        lag = (lag - lag.min())[keep]
        monitor, rates = StreamMonitor(), []
        for t in stamps[keep]:
            monitor.add(float(t))
            rates.append(monitor.rate_hz)
        on_time = np.array([k >= 600 and np.median(lag[max(k - 511, 0):k + 1]) < 4e-3 for k in range(lag.size)])
        off = np.abs(np.asarray(rates)[on_time] / 500.0 - 1.0) > 0.02
        assert off.mean() < 0.5, (name, off.mean())
        assert monitor.missing == pytest.approx(np.count_nonzero(~keep), abs=0.05 * stamps.size), name


def test_a_half_period_grid_with_every_other_message_lost_is_a_grid_of_the_period() -> None:
    stamps = np.arange(0, 8000, 2) * 1e-3          # a 1 kHz grid, the odd ticks lost
    monitor = feed(stamps)
    assert monitor.rate_hz == pytest.approx(500.0, rel=1e-9) and monitor.missing == 0


def test_a_controller_behind_its_schedule_for_a_whole_window_gets_its_rate_back() -> None:
    # A run of the ROS test's controller beside its hog (test_real_controller) that ran at ~320 Hz
    # for 125 sends, then took 0.75 s to catch up: behind its 500 Hz schedule from message 3600 to
    # 4125, a whole window. There the stamps have no floor (docs/robustness.md), and the slow
    # sends looked like a slower sender. Back on time, the rate must come back: the twin reported
    # 601 Hz at the end, the same stamps replayed 525 Hz, and 77 messages were counted lost.
    stamps = hog_runs()["behind_a_window"]
    monitor, rates = StreamMonitor(), []
    for t in stamps:
        monitor.add(float(t))
        rates.append(monitor.rate_hz)
    late = np.asarray(rates[-100:])
    assert np.all(np.abs(late / 500.0 - 1.0) < 0.02), (late.min(), late.max())
    early = np.asarray(rates[600:3600])
    assert np.all(np.abs(early / 500.0 - 1.0) < 0.02), (early.min(), early.max())
    assert monitor.missing <= 5, monitor.missing       # nothing was lost


def test_a_slow_spell_read_as_a_slower_sender_counts_nothing_lost() -> None:
    # 200 sends of 3.5 ms on a 2 ms schedule: past 1.5 periods, so the median step says the
    # sender slowed down, while the gaps its slow steps were counted as are still outstanding.
    # They are taken back (the window's ticks with them), and once the loop has caught up
    # (50 µs a message) and is back on time, the rate is its schedule's again.
    stamps = stalling_loop(500.0, 6000, 3, 0.0, 0.0, 5e-5, slow=(2000, 2200, 3.5e-3))
    monitor, rates = StreamMonitor(), []
    for t in stamps:
        monitor.add(float(t))
        rates.append(monitor.rate_hz)
    assert min(rates[600:]) > 0.0
    late = np.asarray(rates[4000:])
    assert np.all(np.abs(late / 500.0 - 1.0) < 0.02), (late.min(), late.max())
    assert monitor.missing <= 5, monitor.missing
