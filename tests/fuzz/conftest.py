"""The fuzz suite's tally: cases per class of bad input, printed at the end."""

from __future__ import annotations


def pytest_terminal_summary(terminalreporter):
    from tests.fuzz.fuzz_harness import COUNTS
    if not COUNTS:
        return
    terminalreporter.section("input fuzz: cases per class")
    classes = sorted({k for k, _ in COUNTS})
    for k in classes:
        parts = {o: n for (c, o), n in COUNTS.items() if c == k}
        total = sum(parts.values())
        detail = ", ".join(f"{n} {o}" for o, n in sorted(parts.items()))
        terminalreporter.write_line(f"{k:12s} {total:6d} cases ({detail})")
    terminalreporter.write_line(f"{'all':12s} {sum(COUNTS.values()):6d} cases; any traceback, "
                                "hang or other exception fails its test")
