"""The answers a node published per input stamp, so that a duplicate input (the lock-step replay
re-sends a sample it got no answer for) is answered again with exactly the same messages
instead of being processed twice."""

from __future__ import annotations

from collections import OrderedDict
from typing import Any


class ReplyCache:
    """The messages published in answer to the last ``size`` input stamps.

    :meth:`record` stores (publisher, message) pairs under a stamp; :meth:`replay` publishes
    them again and returns True, or returns False for a stamp it has no answer for."""

    def __init__(self, size: int = 64) -> None:
        self.size = int(size)
        self._answers: OrderedDict[int, list[tuple[Any, Any]]] = OrderedDict()
        self.duplicates = 0

    def record(self, stamp: int, publisher: Any, msg: Any) -> None:
        self._answers.setdefault(int(stamp), []).append((publisher, msg))
        self._answers.move_to_end(int(stamp))
        while len(self._answers) > self.size:
            self._answers.popitem(last=False)

    def answered(self, stamp: int) -> bool:
        return int(stamp) in self._answers

    def replay(self, stamp: int) -> bool:
        """Publish the answer to ``stamp`` again (a duplicate input); False if none is held."""
        answer = self._answers.get(int(stamp))
        if answer is None:
            return False
        self.duplicates += 1
        for pub, msg in answer:
            pub.publish(msg)
        return True
