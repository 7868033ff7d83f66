"""The recorder's deafness rule (fish_twin.bag.deaf): stop only when the recording contradicts the graph."""

from __future__ import annotations

from fish_twin.bag.deaf import DeafWatch


def run(watch: DeafWatch, counts: list[list[int]], published: list[bool], *, total_extra: int = 0,
        tail_accepting: bool = False) -> list[bool]:
    """One tick per second with the given chain counts; the answers."""
    return [watch.tick(float(t), chain_counts=c, chain_published=published, total=sum(c) + total_extra,
                       diagnostics_published=True, tail_accepting=tail_accepting)
            for t, c in enumerate(counts)]


def test_a_published_chain_topic_silent_while_the_next_flows_is_deaf_after_the_timeout() -> None:
    # Tail states flow, commands (published) never arrive: deaf from the first tick, for 3 s.
    counts = [[0, 100 * k, 100 * k] for k in range(1, 7)]
    assert run(DeafWatch(3.0), counts, [True, True, True]) == [False, False, False, True, True, True]
    # motor/state stops (5 samples, then silence) while commands and tail states flow: deaf
    # from the second tick on.
    counts = [[100 * k, 100 * k, 5] for k in range(1, 7)]
    assert run(DeafWatch(3.0), counts, [True, True, True]) == [False, False, False, False, True, True]


def test_a_topic_without_publishers_or_a_graph_at_rest_is_not_deaf() -> None:
    # Nobody publishes motor/state (no motor_power in this graph): its silence says nothing.
    counts = [[100 * k, 100 * k, 0] for k in range(1, 8)]
    assert not any(run(DeafWatch(3.0), counts, [True, True, False]))
    # A paused controller: nothing grows anywhere, the publishers stay. Not deaf.
    counts = [[500, 500, 500]] * 8
    assert not any(run(DeafWatch(3.0), counts, [True, True, True], total_extra=10))
    # Everything flows.
    counts = [[100 * k, 100 * k, 100 * k] for k in range(1, 8)]
    assert not any(run(DeafWatch(3.0), counts, [True, True, True]))


def test_a_break_in_the_deaf_stretch_restarts_the_clock() -> None:
    # Deaf for 2 s, then the commands arrive once, then deaf again: 3 s counted from the break.
    counts = [[0, 100, 100], [0, 200, 200], [10, 300, 300], [10, 400, 400], [10, 500, 500], [10, 600, 600],
              [10, 700, 700]]
    assert run(DeafWatch(3.0), counts, [True, True, True]) == [False, False, False, False, False, False, True]


def test_nothing_recorded_or_commands_accepted_but_none_recorded_is_deaf() -> None:
    watch = DeafWatch(2.0)
    answers = [watch.tick(float(t), chain_counts=[0, 0, 0], chain_published=[True, True, True], total=0,
                          diagnostics_published=True, tail_accepting=False) for t in range(4)]
    assert answers == [False, False, True, True]
    watch = DeafWatch(2.0)
    answers = [watch.tick(float(t), chain_counts=[0, 0, 0], chain_published=[True, True, True], total=40,
                          diagnostics_published=True, tail_accepting=True) for t in range(4)]
    assert answers == [False, False, True, True]
    watch.reset()
    assert not watch.tick(10.0, chain_counts=[0, 0, 0], chain_published=[True, True, True], total=40,
                          diagnostics_published=True, tail_accepting=True)
