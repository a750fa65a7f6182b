"""The loop skeleton: the one sequence of stages both measured-data loops run.

The static force loop (:mod:`.static_loop`) and the supply loop (:mod:`.supply_loop`) answer one
question - which named effect does the residual of the fitted model need - in one way:

1. **baseline** - fit the model without effects;
2. rounds, each of them:

   a. **screen** every open candidate against the current model (a score or likelihood-ratio test);
   b. **trial** - fit the promising candidates and score each on data the fit did not see
      (cross-validation, or held-out runs);
   c. **judge** - add the best candidate if it pays enough, or name none (and say why);
   d. **fallback** - when none is named, a labelled data-driven correction for the structure left,
      if the loop adds one within its rounds; it ends them;

3. **close** - a reason for every candidate the rounds left open;
4. **polish** - the final fit and its standard errors;
5. **held-out judgement** - what was added is kept only if it pays on the held-out data;
6. **equivalence** - other sets of effects that explain the data as well;
7. **correction** - the data-driven correction of a loop that tries it after its rounds;
8. **report**.

This module owns that order, the stop of the rounds, and what the stages share (:class:`LoopState`:
the current model, the effects added with their evidence, the candidates refused with why, one record
per round), and the progress calls (:class:`Progress`) through which a caller shows how far the loop
is and cancels it (the callback may raise; every stage reports before its work starts).

A loop supplies what depends on its data - its fit, its residual and screen, its candidates, its
held-out metric, its equivalence test and its correction - as an object with the methods of
:class:`LoopPieces`. A stage the loop does at another point is a method that does nothing (the
supply loop judges its trials on held-out runs within each round, so its held-out judgement after
the rounds has nothing left to do; the static loop adds its data-driven correction within the
rounds).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Generic, Protocol, TypeVar

FitT = TypeVar("FitT")
RoundT = TypeVar("RoundT")
RecordT = TypeVar("RecordT")
ReportT = TypeVar("ReportT", covariant=True)


@dataclass(frozen=True)
class Decision:
    """What a round decided: ``name`` the effect to add (None: nothing, the rounds stop), ``reason``
    why in words, ``evidence`` what the loop reports beside the name, ``last`` True when no round may
    follow this addition (a data-driven correction explains the rest)."""

    name: str | None
    reason: str
    evidence: dict = field(default_factory=dict)
    last: bool = False


@dataclass
class LoopState(Generic[FitT, RecordT]):
    """What the stages share: the ``baseline`` fit, the ``current`` model (after the rounds and the
    polish: the final one), the decisions ``added`` in order, the candidates ``rejected`` (name ->
    reason) and one record per round (``rounds``, the loop's own record type)."""

    baseline: FitT
    current: FitT
    added: list[Decision] = field(default_factory=list)
    rejected: dict[str, str] = field(default_factory=dict)
    rounds: list[RecordT] = field(default_factory=list)

    def added_names(self) -> list[str]:
        return [d.name for d in self.added]


class LoopPieces(Protocol[FitT, RoundT, RecordT, ReportT]):
    """The stages of :func:`run_skeleton`, as one loop does them (module notes). ``round_no`` counts
    the rounds from 1; ``RoundT`` is what a loop's round carries from its screen to its decision."""

    def baseline(self) -> FitT:
        """Check the data, split off the held-out part and fit the baseline."""

    def another_round(self, state: LoopState[FitT, RecordT], round_no: int) -> bool:
        """Whether round ``round_no`` is run (the budget of rounds or effects, what is left to explain)."""

    def screen(self, state: LoopState[FitT, RecordT], round_no: int) -> RoundT:
        """Score every open candidate against ``state.current``."""

    def trial(self, state: LoopState[FitT, RecordT], round_no: int, screened: RoundT) -> RoundT:
        """Fit the candidates the screen found promising and score each on unseen data."""

    def judge(self, state: LoopState[FitT, RecordT], tried: RoundT) -> Decision:
        """The best trial if it pays, else a Decision naming nothing; refusals go to ``state.rejected``."""

    def fallback(self, state: LoopState[FitT, RecordT], tried: RoundT, decision: Decision) -> Decision:
        """When ``decision`` names nothing: the data-driven correction as the decision, or ``decision``."""

    def record(self, tried: RoundT, decision: Decision) -> RecordT:
        """The round's record in the report."""

    def accept(self, state: LoopState[FitT, RecordT], tried: RoundT, decision: Decision) -> None:
        """Make the model with the decided effect ``state.current``."""

    def close(self, state: LoopState[FitT, RecordT]) -> None:
        """A reason in ``state.rejected`` for every candidate the rounds left without one."""

    def polish(self, state: LoopState[FitT, RecordT]) -> None:
        """The final fit (``state.current``) and the standard errors."""

    def judge_heldout(self, state: LoopState[FitT, RecordT]) -> None:
        """The held-out errors before and after; what was added and does not pay there is not claimed."""

    def equivalents(self, state: LoopState[FitT, RecordT]) -> None:
        """Other sets of effects that explain the data as well."""

    def correct(self, state: LoopState[FitT, RecordT]) -> None:
        """The data-driven correction tried after the rounds."""

    def report(self, state: LoopState[FitT, RecordT]) -> ReportT:
        """The report."""


def run_skeleton(pieces: LoopPieces[FitT, RoundT, RecordT, ReportT]) -> ReportT:
    """Run the stages of a loop (module notes) with ``pieces`` and return its report."""
    baseline = pieces.baseline()
    state: LoopState = LoopState(baseline, baseline)
    round_no = 1
    while pieces.another_round(state, round_no):
        tried = pieces.trial(state, round_no, pieces.screen(state, round_no))
        decision = pieces.judge(state, tried)
        if decision.name is None:
            decision = pieces.fallback(state, tried, decision)
        state.rounds.append(pieces.record(tried, decision))
        if decision.name is None:
            break
        pieces.accept(state, tried, decision)
        state.added.append(decision)
        if decision.last:
            break
        round_no += 1
    pieces.close(state)
    pieces.polish(state)
    pieces.judge_heldout(state)
    pieces.equivalents(state)
    pieces.correct(state)
    return pieces.report(state)


class Progress:
    """A loop's progress, to ``say(fraction, message)`` (the caller's callback; it may raise to
    cancel the loop): :meth:`stage` at the start of each stage, :meth:`tick` before each unit of work
    within one (a replay), which repeats the stage's fraction and message with a count."""

    def __init__(self, say: Callable[[float, str], None] | None, fraction: float = 0.0, message: str = ""):
        self.say = say or (lambda fraction, message: None)
        self.fraction, self.message, self.ticks = fraction, message, 0

    def stage(self, fraction: float, message: str) -> None:
        self.fraction, self.message = fraction, message
        self.say(fraction, message)

    def tick(self) -> None:
        self.ticks += 1
        self.say(self.fraction, f"{self.message} (replay {self.ticks})")
