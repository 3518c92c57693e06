"""A user's tests of a tracker on the recorded s_turns maneuver (public API and plugin only)."""

import dataclasses

import isjc_cosim as ic


class Overconfident:
    """A deliberately bad tracker: the built-in one, reporting 1/100 of its covariance."""

    model = "overconfident"

    def __init__(self, scenario):
        self.inner = ic.build_tracker(scenario)

    def initialise(self, beta, snr):
        return self._shrink(self.inner.initialise(beta, snr))

    def predict(self):
        return self.inner.predict()

    def update(self, beta, snr):
        return self._shrink(self.inner.update(beta, snr))

    @staticmethod
    def _shrink(post):
        return dataclasses.replace(post, cov=post.cov / 100.0)


def test_builtin_imm_keeps_c4_on_s_turns(isjc_scenario, isjc_run):
    sc = isjc_scenario(**{"tracker.model": "imm"})
    run = isjc_run("s_turns", scenario=sc, n_slots=12)
    assert (run.slots["tracker_model"] == "imm").all()
    ic.assert_c4(run.slots)


def test_overconfident_tracker_is_consistent(isjc_scenario, isjc_run):
    sc = isjc_scenario()
    run = isjc_run("s_turns", scenario=sc, tracker=Overconfident(sc), n_slots=12)
    assert (run.slots["tracker_model"] == "overconfident").all()
    ic.assert_consistent(run.slots, burn_in=3)
