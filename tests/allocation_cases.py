"""The synthetic slot problems of the allocation tests (kept in the package, where the
benchmark reaches them too: :mod:`isjc_cosim.synthetic.slot_problems`)."""

from isjc_cosim.synthetic.slot_problems import make_slot_problems

__all__ = ["make_slot_problems"]
