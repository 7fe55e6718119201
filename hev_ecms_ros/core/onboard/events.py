"""What an onboard step hands back to its caller besides its results: inputs it rejected and
fallbacks it took, each with the reason (a node counts them on /diagnostics and logs them)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Rejected:
    """An input the step could not use (it changed no state), and why."""

    reason: str


@dataclass(frozen=True)
class Fallback:
    """The step went on without something it wanted (e.g. no history window), and why."""

    reason: str


@dataclass(frozen=True)
class Repaired:
    """The step repaired an input instead of using it as measured (held a value, interpolated a
    gap, skipped a sample it had nothing to hold for, ...): ``kind`` names the policy case
    (a /diagnostics counter, one per event); ``seconds`` the span of the sample grid a span
    repair covers (a dropout's or an interpolation's missing samples × dt; also counted, under
    ``<kind>_s``), None for a repair of one sample."""

    kind: str
    reason: str
    seconds: float | None = None


@dataclass(frozen=True)
class Skipped:
    """A demand sample the history step flagged ``Quality.SKIPPED`` (it had nothing usable to
    hold): the ecms step does not split it (no β, no split is published for it)."""

    stamp_ns: int
    time_s: float
