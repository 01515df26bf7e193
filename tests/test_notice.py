"""firmware/notice.py: a rate-limited count of events for the radio."""
from firmware.notice import Tally


def test_a_tally_says_the_count_once_enough_are_unsaid_and_time_has_passed():
    t = Tally(every=1.0, after=3)
    said = [(k * 0.25, n) for k in range(12) if (n := t.count(k * 0.25))]
    assert said == [(0.5, 3), (1.5, 4), (2.5, 4)]
    assert t.total == 12


def test_a_tally_of_one_says_the_first_at_once():
    t = Tally(every=1.0)
    assert t.count(5.0) == 1 and t.count(5.5) is None and t.count(6.0) == 2
