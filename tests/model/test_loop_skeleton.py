"""The loop skeleton (bifac3_model.identification.skeleton): the order of its stages, when its rounds
stop, and what it keeps between them, on pieces that only record what they are asked."""

import pytest

from bifac3_model.identification.skeleton import Decision, Progress, run_skeleton


class Pieces:
    """Pieces whose round ``k`` decides ``plan[k - 1]`` (a name, None, or (name, last))."""

    def __init__(self, plan, max_rounds=10, fallback=None):
        self.plan, self.max_rounds, self.fallback_name, self.calls = plan, max_rounds, fallback, []

    def baseline(self):
        self.calls.append("baseline")
        return "fit0"

    def another_round(self, state, round_no):
        self.calls.append(f"another_round {round_no}")
        return round_no <= min(self.max_rounds, len(self.plan))

    def screen(self, state, round_no):
        self.calls.append(f"screen {round_no}")
        return {"round": round_no}

    def trial(self, state, round_no, screened):
        self.calls.append(f"trial {round_no}")
        return screened | {"tried": True}

    def judge(self, state, tried):
        self.calls.append(f"judge {tried['round']}")
        step = self.plan[tried["round"] - 1]
        name, last = step if isinstance(step, tuple) else (step, False)
        if name is None:
            state.rejected[f"candidate {tried['round']}"] = "does not pay"
        return Decision(name, f"round {tried['round']}", {"round": tried["round"]}, last)

    def fallback(self, state, tried, decision):
        self.calls.append(f"fallback {tried['round']}")
        return Decision(self.fallback_name, "generic", last=True) if self.fallback_name else decision

    def record(self, tried, decision):
        return (tried["round"], decision.name)

    def accept(self, state, tried, decision):
        self.calls.append(f"accept {decision.name}")
        state.current = f"fit with {decision.name}"

    def close(self, state):
        self.calls.append("close")

    def polish(self, state):
        self.calls.append("polish")

    def judge_heldout(self, state):
        self.calls.append("judge_heldout")

    def equivalents(self, state):
        self.calls.append("equivalents")

    def correct(self, state):
        self.calls.append("correct")

    def report(self, state):
        self.calls.append("report")
        return state


AFTER_ROUNDS = ["close", "polish", "judge_heldout", "equivalents", "correct", "report"]


def test_rounds_add_effects_until_one_names_nothing_then_the_final_stages_run_in_order():
    pieces = Pieces(["a", "b", None, "never"])
    state = run_skeleton(pieces)
    assert state.added_names() == ["a", "b"] and state.baseline == "fit0" and state.current == "fit with b"
    assert state.rounds == [(1, "a"), (2, "b"), (3, None)]
    assert state.rejected == {"candidate 3": "does not pay"}
    assert [d.evidence for d in state.added] == [{"round": 1}, {"round": 2}]
    assert pieces.calls == ["baseline",
                            "another_round 1", "screen 1", "trial 1", "judge 1", "accept a",
                            "another_round 2", "screen 2", "trial 2", "judge 2", "accept b",
                            "another_round 3", "screen 3", "trial 3", "judge 3", "fallback 3", *AFTER_ROUNDS]


def test_the_rounds_stop_when_the_loop_says_so_or_after_a_last_addition():
    pieces = Pieces(["a", "b", "c"], max_rounds=2)
    assert run_skeleton(pieces).added_names() == ["a", "b"]
    assert pieces.calls[-7:] == ["another_round 3", *AFTER_ROUNDS]
    pieces = Pieces(["a", ("b", True), "c"])
    assert run_skeleton(pieces).added_names() == ["a", "b"]
    assert pieces.calls[-7:] == ["accept b", *AFTER_ROUNDS]
    pieces = Pieces([])
    state = run_skeleton(pieces)
    assert state.rounds == [] and state.current == "fit0"
    assert pieces.calls == ["baseline", "another_round 1", *AFTER_ROUNDS]


def test_a_round_that_names_nothing_falls_back_to_the_correction_and_ends_the_rounds():
    pieces = Pieces(["a", None, "never"], fallback="generic correction")
    state = run_skeleton(pieces)
    assert state.added_names() == ["a", "generic correction"] and state.added[-1].last
    assert state.rounds == [(1, "a"), (2, "generic correction")]
    assert pieces.calls[-8:] == ["fallback 2", "accept generic correction", *AFTER_ROUNDS]


def test_progress_repeats_the_stage_with_a_count_of_replays_and_may_cancel():
    said = []
    progress = Progress(lambda f, m: said.append((f, m)), 0.0, "baseline fit")
    progress.tick()
    progress.stage(0.5, "round 1: fitting leak_c")
    progress.tick()
    assert said == [(0.0, "baseline fit (replay 1)"), (0.5, "round 1: fitting leak_c"),
                    (0.5, "round 1: fitting leak_c (replay 2)")]
    Progress(None).stage(0.1, "nobody listens")

    def cancel(fraction, message):
        raise KeyboardInterrupt(message)

    with pytest.raises(KeyboardInterrupt, match="round 2"):
        Progress(cancel).stage(0.2, "round 2")
