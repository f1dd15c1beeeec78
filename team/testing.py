"""A bus without Zenoh, for stepping an agent's logic in a test (dora's node testing).

`FakeBus` keeps to `team.bus.BusLike`: a test feeds inputs by topic (through
the codec, as the wire would carry them, so what an agent sees is what it
would decode), steps the agent by hand and reads what it published, per topic,
in order. Malformed payloads go through the same decode-and-count path as on
the real bus. Queries are answered by what the test registers, tokens and
queryables are kept for the test to inspect.

Test code only: no agent imports it.
"""

from __future__ import annotations

import fnmatch
import threading
from collections.abc import Callable, Iterator
from typing import Any, Literal

from team import codec, keys
from team.bus import BusStats, Inbox, Wake, delivery

__all__ = ["FakeBus", "FakePublisher"]


class FakePublisher:
    """Captures every message put, after a round trip through the codec."""

    def __init__(self, bus: FakeBus, topic: keys.Topic, compress: bool) -> None:
        self.topic = topic
        self.key = keys.key(bus.team, topic)
        self.sent: list[Any] = []
        self._bus = bus
        self._compress = compress

    def put(self, msg: Any) -> None:
        if not isinstance(msg, self.topic.type):
            raise TypeError(f"{self.key} carries {self.topic.type.__name__}, not {type(msg)}")
        wire = codec.encode(msg, compress=self._compress)
        self.sent.append(codec.decode_as(self.topic.type, wire))
        self._bus.stats.published(self.topic.suffix)
        self._bus.deliver_local(self.topic, wire)


class FakeBus:
    """`BusLike` in memory: feed(topic, msg) in, sent(topic) out."""

    def __init__(self, team: str = "fake") -> None:
        self.team = team
        self.stats = BusStats()
        self.wake: threading.Event | Wake = Wake()
        self.publishers: dict[str, list[FakePublisher]] = {}
        self._handlers: dict[str, list[Callable[[bytes], None]]] = {}
        self.tokens: set[str] = set()
        self.queryables: dict[str, Callable[[], bytes | None]] = {}
        self.answers: dict[str, list[bytes]] = {}
        self.closed = False

    # --- BusLike --------------------------------------------------------------

    def publisher(
        self,
        topic: keys.Topic,
        *,
        compress: bool = False,
        express: bool = True,
        congestion: Literal["drop", "block"] = "drop",
    ) -> FakePublisher:
        pub = FakePublisher(self, topic, compress)
        self.publishers.setdefault(topic.suffix, []).append(pub)
        return pub

    def subscribe(
        self,
        topic: keys.Topic,
        *,
        mode: Literal["latest", "fifo"] = "latest",
        depth: int = 64,
        on_message: Callable[[Any], None] | None = None,
        on_malformed: Callable[[str], Any] | None = None,
    ) -> Inbox[Any]:
        inbox: Inbox[Any] = Inbox(mode, depth, self.wake)
        handle = delivery(topic, self.stats, on_message or inbox.put, on_malformed)
        self._handlers.setdefault(topic.suffix, []).append(handle)
        return inbox

    def declare_token(self, key_expr: str) -> str:
        self.tokens.add(key_expr)
        return key_expr

    def declare_queryable(self, key_expr: str, reply: Callable[[], bytes | None]) -> str:
        self.queryables[key_expr] = reply
        return key_expr

    def get(self, selector: str, timeout_s: float = 1.0) -> Iterator[tuple[str, bytes]]:
        for key, payloads in list(self.answers.items()):
            if fnmatch.fnmatchcase(key, selector.replace("**", "*")):
                for payload in payloads:
                    yield key, payload

    def alive(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        pattern = key_expr.replace("**", "*")
        return sorted(t for t in self.tokens if fnmatch.fnmatchcase(t, pattern))

    def close(self) -> None:
        self.closed = True

    # --- for the test -----------------------------------------------------------

    def feed(self, topic: keys.Topic, msg: Any, *, compress: bool = False) -> None:
        """Deliver `msg` to every subscription on `topic`, as if a peer had put it."""
        if not isinstance(msg, topic.type):
            raise TypeError(f"{topic.suffix} carries {topic.type.__name__}, not {type(msg)}")
        self.feed_payload(topic, codec.encode(msg, compress=compress))

    def feed_payload(self, topic: keys.Topic, payload: bytes) -> None:
        """Deliver raw bytes (e.g. malformed ones) to every subscription on `topic`."""
        for handle in self._handlers.get(topic.suffix, []):
            handle(payload)

    def deliver_local(self, topic: keys.Topic, payload: bytes) -> None:
        """What this bus published reaches its own subscriptions too, as Zenoh's does."""
        self.feed_payload(topic, payload)

    def sent(self, topic: keys.Topic) -> list[Any]:
        """Every message published on `topic`, oldest first."""
        return [m for pub in self.publishers.get(topic.suffix, []) for m in pub.sent]

    def last(self, topic: keys.Topic) -> Any:
        """The newest message published on `topic`; AssertionError when there is none."""
        sent = self.sent(topic)
        assert sent, f"nothing was published on {topic.suffix}"
        return sent[-1]

    def answer(self, selector_key: str, *messages: Any) -> None:
        """Replies a later `get` on a matching selector receives (encoded messages)."""
        self.answers[selector_key] = [codec.encode(m) for m in messages]

    def query(self, key_expr: str) -> Any:
        """Ask a queryable this bus declared; the decoded reply or None."""
        payload = self.queryables[key_expr]()
        return None if payload is None else codec.decode(payload)
