"""The progress reports of long steps reach the listener of their context only."""

import threading

from vbitools.progress import listening, report


def test_reports_reach_the_listener_and_are_clipped_to_the_unit_interval():
    heard = []
    with listening(lambda stage, fraction: heard.append((stage, fraction))):
        report("tuning", 0.25)
        report("tuning", 1.5)
        report("windows", -1)
    report("after", 0.5)   # nobody listens any more
    assert heard == [("tuning", 0.25), ("tuning", 1.0), ("windows", 0.0)]


def test_nested_listeners_and_threads_are_independent():
    outer, inner, other = [], [], []
    with listening(lambda s, f: outer.append(f)):
        with listening(lambda s, f: inner.append(f)):
            report("a", 0.1)
        report("a", 0.2)

        def worker():
            with listening(lambda s, f: other.append(f)):
                report("b", 0.3)
        thread = threading.Thread(target=worker)
        thread.start()
        thread.join()
        with listening(None):
            report("a", 0.4)
    assert (outer, inner, other) == ([0.2], [0.1], [0.3])
