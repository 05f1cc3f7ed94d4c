"""Cycle-level timing: FIFO-coupled units, computed from the functional units' item streams.

network.py describes a timing network (units, FIFO depths, items with their service times and
parents); fast.py computes every item's start, finish and leave cycle by an exact recurrence whose
cost grows with the number of items, not cycles; stepped.py is the deliberately simple reference that
steps cycle by cycle, for small networks. The two must agree exactly (tests/timing/test_timing.py).
"""
