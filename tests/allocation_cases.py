"""The synthetic slot problems of the allocation tests (kept in the package, where the
benchmark reaches them too: :mod:`isjc_cosim.isjc.allocation.synthetic`)."""

from isjc_cosim.isjc.allocation.synthetic import make_slot_problems

__all__ = ["make_slot_problems"]
