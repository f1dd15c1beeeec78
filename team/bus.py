"""The team's Zenoh bus: one session per process, typed publish/subscribe.

Callbacks run on Zenoh's threads and stay thin: decode (which validates), then
hand the message to an `Inbox` the agent's loop drains. Latest-only inboxes
for frames and commands, bounded FIFOs where every sample matters. A sample
that fails to decode is dropped, counted per reason and logged once per key
every few seconds; it never reaches the agent.

Large payloads go through Zenoh shared memory when it is enabled on both ends
(DESIGN §2); across hosts Zenoh falls back to the network by itself.
"""

from __future__ import annotations

import collections
import json
import logging
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Generic, Literal, Protocol, TypeVar

import zenoh

from team import codec, frame_ring, keys
from team.config import ConfigError, ZenohConfig
from team.frame_ring import FrameRing, frame_encoder
from team.messages import RgbdFrame
from team.security import SessionSecurity, secure_endpoint

M = TypeVar("M")
SessionMode = Literal["peer", "client", "router"]
log = logging.getLogger("team.bus")

# Payloads at least this large are written into shared memory when it is on.
SHM_THRESHOLD_BYTES = 16 * 1024
# One log line per key and fault at most this often.
DROP_LOG_PERIOD_S = 5.0
# Under mtls, an agent that has met no peer this long after opening says so once.
ALONE_WARNING_S = 5.0


class UnreachableError(ConnectionError):
    """No connect endpoint let this session in: nothing listens, or TLS refused it."""

    def __init__(
        self,
        connect: tuple[str, ...],
        security: SessionSecurity | None,
        cause: Exception | None = None,
    ) -> None:
        where = ", ".join(secure_endpoint(e) if security else e for e in connect)
        if security is not None:
            why = (
                f"no team there, or it refused {security.certificate} "
                "(a certificate of another CA, or the team runs without mtls)"
            )
        else:
            why = 'no team there, or it runs with zenoh.security = "mtls"'
        detail = f" ({type(cause).__name__})" if cause is not None else ""
        super().__init__(f"cannot join the team at {where}: {why}{detail}")


def zenoh_config(
    settings: ZenohConfig,
    *,
    listen: tuple[str, ...] | None = None,
    connect: tuple[str, ...] | None = None,
    security: SessionSecurity | None = None,
    connect_timeout_s: float | None = None,
    mode: SessionMode = "peer",
) -> zenoh.Config:
    """The one place that turns team settings and CLI endpoints into a Zenoh config.

    The launcher is a router (`mode="router"`) and the agents it starts are its
    clients (ZenohConfig.agent_mode), so a tool that connects to the team's
    endpoint, in peer or client mode, is answered for the whole team at once.

    With `security` (from `team.security.session_security`), every endpoint is a
    TLS one, both ends of each link show a certificate of the team's CA, and the
    team's access rules apply to every link. With `connect_timeout_s`, opening fails
    when no connect endpoint lets the session in in time (a tool must not wait on
    nothing).

    The launcher is a router (`mode="router"`) and the agents it starts are its
    clients (ZenohConfig.agent_mode), so a tool that connects to the team's
    endpoint, in peer or client mode, is answered for the whole team at once.
    """
    listen, connect = tuple(listen or ()), tuple(connect or ())
    if security is not None:
        listen = tuple(secure_endpoint(e) for e in listen)
        connect = tuple(secure_endpoint(e) for e in connect)
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(settings.multicast_scouting))
    conf.insert_json5("transport/shared_memory/enabled", json.dumps(settings.shared_memory))
    if connect_timeout_s is not None and connect:
        conf.insert_json5("connect/timeout_ms", json.dumps(round(connect_timeout_s * 1000)))
        conf.insert_json5("connect/exit_on_failure", "true")
    if security is not None:
        tls = {
            "root_ca_certificate": str(security.ca_certificate),
            "listen_certificate": str(security.certificate),
            "listen_private_key": str(security.private_key),
            "connect_certificate": str(security.certificate),
            "connect_private_key": str(security.private_key),
            "enable_mtls": True,
            # Peers dial each other at whatever address gossip gave: the identity is the
            # certificate's common name, checked against the team CA, not the host name.
            "verify_name_on_connect": False,
        }
        conf.insert_json5("transport/link/tls", json.dumps(tls))
        conf.insert_json5("access_control", json.dumps(security.access_control))
    return conf


@dataclass(slots=True)
class _Rate:
    """Messages per second over a sliding second, cheap enough for every sample.

    No lock: a Zenoh callback ticks it for every sample, and on a busy machine
    a lock and a Counter cost a small message ~15 us of cold-cache time. In
    CPython, with the GIL, `deque.append` is atomic and `count += 1` (an int
    slot) runs no Python code another thread could switch in; readers copy
    the deque before iterating it.
    """

    stamps: collections.deque[float] = field(default_factory=lambda: collections.deque(maxlen=4096))
    count: int = 0

    def tick(self, now: float) -> None:
        self.stamps.append(now)
        self.count += 1

    def per_second(self, now: float, window_s: float = 2.0) -> float:
        recent = sum(1 for t in self.stamps.copy() if now - t <= window_s)
        return recent / window_s


class BusStats:
    """Counters and rates the agent reports in its status. Thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.rates: dict[str, _Rate] = collections.defaultdict(_Rate)
        self.counters: collections.Counter[str] = collections.Counter()
        self._last_log: dict[tuple[str, str], float] = {}
        self._suppressed: collections.Counter[tuple[str, str]] = collections.Counter()

    def rate(self, direction: Literal["in", "out"], label: str) -> _Rate:
        """The rate object one publisher or subscription ticks for every sample."""
        with self._lock:
            return self.rates[f"{direction}:{label}"]

    def received(self, label: str) -> None:
        self.rate("in", label).tick(time.monotonic())

    def published(self, label: str) -> None:
        self.rate("out", label).tick(time.monotonic())

    def count(self, counter: str) -> None:
        with self._lock:
            self.counters[counter] += 1

    def dropped(self, label: str, reason: str, detail: str) -> None:
        """Count a dropped sample; log it, rate-limited per key and reason."""
        now = time.monotonic()
        with self._lock:
            self.counters["dropped"] += 1
            self.counters[f"dropped_{reason}"] += 1
            key = (label, reason)
            last = self._last_log.get(key)
            if last is not None and now - last < DROP_LOG_PERIOD_S:
                self._suppressed[key] += 1
                return
            suppressed = self._suppressed.pop(key, 0)
            self._last_log[key] = now
        more = f" ({suppressed} more since the last report)" if suppressed else ""
        log.warning("dropped a sample on %s: %s: %s%s", label, reason, detail, more)

    def snapshot(self) -> tuple[dict[str, float], dict[str, int]]:
        now = time.monotonic()
        with self._lock:
            ticking = list(self.rates.items())
            counters = dict(self.counters)
        rates = {k: round(r.per_second(now), 2) for k, r in ticking}
        # "received" and "published" are the sums of the per-topic rates' counts.
        for direction, total in (("in:", "received"), ("out:", "published")):
            n = sum(r.count for k, r in ticking if k.startswith(direction))
            if n:
                counters[total] = counters.get(total, 0) + n
        return rates, counters


class Wake:
    """`threading.Event`'s set / clear / is_set / wait, on one bare lock.

    The bus sets it for every sample an inbox takes; an event-driven agent's
    loop waits on it. `threading.Event` wakes its waiter through a Condition:
    the woken thread blocks again on the Condition's lock, still held by the
    setter, and measured here a set reached a waiting thread in ~32 us at the
    median, against ~14-20 us for a released lock. `_flag` is the state; the
    lock only puts waiters to sleep: held while no wake-up is pending, released
    by `set`. A waiter that wakes passes the release on, so every waiter
    returns, as with an Event; `clear` takes a pending release back.
    """

    __slots__ = ("_flag", "_lock")

    def __init__(self) -> None:
        self._flag = False
        self._lock = threading.Lock()
        self._lock.acquire()

    def is_set(self) -> bool:
        return self._flag

    def set(self) -> None:
        self._flag = True
        self._release()

    def clear(self) -> None:
        self._flag = False
        self._lock.acquire(blocking=False)

    def wait(self, timeout: float | None = None) -> bool:
        """True once set (at once if it is); False when `timeout` seconds pass first."""
        if self._flag:
            return True
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._flag:
            if deadline is None:
                self._lock.acquire()
            else:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or not self._lock.acquire(timeout=remaining):
                    return self._flag
        self._release()  # the next waiter, if any, wakes too
        return True

    def _release(self) -> None:
        # Not contextlib.suppress: this runs for every sample an inbox takes.
        try:  # noqa: SIM105
            self._lock.release()
        except RuntimeError:  # already released: a wake-up is pending
            pass


class Inbox(Generic[M]):
    """Where callbacks leave decoded messages for the agent's loop.

    `latest` keeps one message (a newer one replaces it and counts as
    superseded, not lost); `fifo` keeps up to `depth`, dropping the oldest.
    """

    def __init__(
        self,
        mode: Literal["latest", "fifo"] = "latest",
        depth: int = 64,
        wake: threading.Event | Wake | None = None,
    ) -> None:
        self.mode = mode
        self._fifo = mode == "fifo"
        self._depth = 1 if mode == "latest" else depth
        self._items: collections.deque[M] = collections.deque(maxlen=self._depth)
        self._wake = wake
        self.overflowed = 0

    # No lock: deque's append, pop and popleft are atomic, and a callback taking
    # a lock cost ~10 us per sample on a busy machine. The wake event is set
    # after the append and only when clear: the loop clears it before it
    # drains, so an item that skipped the set is still drained.

    def put(self, item: M) -> None:
        if self._fifo and len(self._items) == self._depth:
            self.overflowed += 1
        self._items.append(item)
        wake = self._wake
        if wake is not None and not wake.is_set():
            wake.set()

    def take(self) -> M | None:
        """The newest message (latest mode) or the oldest queued (fifo), or None."""
        try:
            return self._items.popleft() if self._fifo else self._items.pop()
        except IndexError:
            return None

    def drain(self) -> list[M]:
        items: list[M] = []
        while True:
            try:
                items.append(self._items.popleft())
            except IndexError:
                return items

    def __len__(self) -> int:
        return len(self._items)


class Publisher(Generic[M]):
    """A typed publisher on one topic; frames may go through shared memory."""

    def __init__(
        self,
        bus: Bus,
        topic: keys.Topic,
        *,
        compress: bool,
        express: bool,
        congestion: Literal["drop", "block"] = "drop",
    ) -> None:
        self._bus = bus
        self.topic = topic
        self.key = keys.key(bus.team, topic)
        self._compress = compress
        self._rate = bus.stats.rate("out", topic.suffix)
        self._type = topic.type
        self._encode = codec.encoder_for(topic.type)
        self._ring: FrameRing | None = None
        if bus.settings.frame_ring and topic.type is RgbdFrame:
            self._encode, self._ring = frame_encoder(f"{bus.team}-{topic.suffix}")
        self._publisher = bus.session.declare_publisher(
            self.key,
            encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM.with_schema(
                f"msgpack/{topic.type.SCHEMA}"  # type: ignore[attr-defined]
            ),
            congestion_control=zenoh.CongestionControl.DROP
            if congestion == "drop"
            else zenoh.CongestionControl.BLOCK,
            express=express,
        )
        # Whether any subscriber may hear this key now. Under mtls a peer declares its
        # subscription only to those allowed to put there, so a put the access rules
        # would refuse matches no one: Zenoh drops it at the source, and it is
        # counted here as `puts_unheard` (as is a put before anyone subscribed).
        self.heard = _matching(self._publisher.matching_status)
        self._matching = self._publisher.declare_matching_listener(self._on_matching)

    def _on_matching(self, status: zenoh.MatchingStatus) -> None:
        self.heard = _matching(status)

    def put(self, msg: M) -> None:
        if msg.__class__ is not self._type and not isinstance(msg, self._type):
            raise TypeError(f"{self.key} carries {self._type.__name__}, not {type(msg)}")
        payload = self._encode(msg, self._compress)
        self._publisher.put(
            payload if len(payload) < SHM_THRESHOLD_BYTES else self._bus.zbytes(payload)
        )
        self._rate.tick(time.monotonic())
        if not self.heard:
            self._bus.stats.count("puts_unheard")

    def undeclare(self) -> None:
        self._matching.undeclare()
        self._publisher.undeclare()
        if self._ring is not None:
            self._ring.close()


def _matching(status: Any) -> bool:
    """A MatchingStatus's flag (zenoh-python's stub types the property as a bool)."""
    return bool(getattr(status, "matching", status))


class RawPublisher:
    """Puts payloads that are already msgpack messages on one key (large ones via SHM)."""

    def __init__(
        self, bus: Bus, key_expr: str, schema: str, *, congestion: Literal["drop", "block"]
    ) -> None:
        self._bus = bus
        self.key = key_expr
        self._publisher = bus.session.declare_publisher(
            key_expr,
            encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM.with_schema(f"msgpack/{schema}"),
            congestion_control=zenoh.CongestionControl.DROP
            if congestion == "drop"
            else zenoh.CongestionControl.BLOCK,
        )

    def put(self, payload: bytes) -> None:
        self._publisher.put(
            payload if len(payload) < SHM_THRESHOLD_BYTES else self._bus.zbytes(payload)
        )

    def has_subscribers(self) -> bool:
        """Whether a subscriber anywhere matches the key now."""
        return _matching(self._publisher.matching_status)

    def undeclare(self) -> None:
        self._publisher.undeclare()


class PublisherLike(Protocol):
    """What an agent does with a publisher: put a message of the topic's type."""

    def put(self, msg: Any) -> None: ...


class BusLike(Protocol):
    """What an agent may use of its bus: `Bus` over Zenoh, `team.testing.FakeBus` in tests.

    An agent that keeps to this can be stepped without Zenoh, its inputs fed by
    key and its outputs captured (STYLE: hand dependencies in).
    """

    team: str
    stats: BusStats
    wake: threading.Event | Wake

    def publisher(
        self,
        topic: keys.Topic,
        *,
        compress: bool = False,
        express: bool = True,
        congestion: Literal["drop", "block"] = "drop",
    ) -> PublisherLike: ...

    def subscribe(
        self,
        topic: keys.Topic,
        *,
        mode: Literal["latest", "fifo"] = "latest",
        depth: int = 64,
        on_message: Callable[[Any], None] | None = None,
        on_malformed: Callable[[str], Any] | None = None,
    ) -> Inbox[Any]: ...

    def declare_token(self, key_expr: str) -> Any: ...

    def declare_queryable(self, key_expr: str, reply: Callable[[], bytes | None]) -> Any: ...

    def get(self, selector: str, timeout_s: float = 1.0) -> Iterator[tuple[str, bytes]]: ...

    def alive(self, key_expr: str, timeout_s: float = 1.0) -> list[str]: ...

    def close(self) -> None: ...


def delivery(
    topic: keys.Topic,
    stats: BusStats,
    deliver: Callable[[Any], None],
    on_malformed: Callable[[str], Any] | None = None,
) -> Callable[[bytes], None]:
    """What a subscription does with one payload: decode, count, deliver; never raise.

    A payload that fails to decode is dropped and counted (and logged,
    rate-limited); `on_malformed(reason)` may return a stand-in to deliver in its
    place (the simulator's `Rejected`, which stops the robot as a bad command must).
    """
    label = topic.suffix
    decode: Callable[[bytes], Any] = frame_ring.decoder_for(topic.type)
    tick = stats.rate("in", label).tick
    monotonic = time.monotonic

    def handle(payload: bytes) -> None:
        try:
            msg: Any = decode(payload)
        except Exception as exc:  # never let a bad sample kill Zenoh's thread
            malformed = isinstance(exc, codec.DecodeError)
            reason = str(exc) if malformed else f"{type(exc).__name__}: {exc}"
            stats.dropped(label, "malformed" if malformed else "error", reason)
            if on_malformed is None:
                return
            try:
                msg = on_malformed(reason)
            except Exception as handler_exc:
                stats.dropped(label, "handler", f"{type(handler_exc).__name__}: {handler_exc}")
                return
            if msg is None:
                return
        else:
            tick(monotonic())
        try:
            deliver(msg)
        except Exception as exc:
            stats.dropped(label, "handler", f"{type(exc).__name__}: {exc}")

    return handle


class Bus:
    """One Zenoh session and everything declared on it; close() undeclares all."""

    def __init__(
        self,
        team: str,
        settings: ZenohConfig,
        *,
        listen: tuple[str, ...] = (),
        connect: tuple[str, ...] = (),
        wake: threading.Event | Wake | None = None,
        security: SessionSecurity | None = None,
        connect_timeout_s: float | None = None,
        mode: SessionMode = "peer",
    ) -> None:
        if settings.security != "off" and security is None:
            raise ConfigError(
                f"zenoh.security = {settings.security!r}: this session needs its certificate "
                "(team.security.session_security)"
            )
        self.team = team
        self.settings = settings
        self.stats = BusStats()
        self.wake: threading.Event | Wake = wake or Wake()
        self._declared: list[Any] = []
        self._closed = False
        conf = zenoh_config(
            settings,
            listen=listen,
            connect=connect,
            security=security,
            connect_timeout_s=connect_timeout_s,
            mode=mode,
        )
        try:
            self.session = zenoh.open(conf)
        except Exception as exc:
            if connect_timeout_s is None or not connect:
                raise
            raise UnreachableError(connect, security, exc) from None
        self._shm: Any = None
        self._shm_policy: Any = None
        if settings.shared_memory:
            self._shm = _make_shm_provider(settings.shm_pool_mb)
            from zenoh import shm

            # Allocate; else collect the chunks readers have released; else defragment
            # and retry. Garbage collection alone could refuse a 2 MB frame in a pool
            # fragmented by smaller ones, and frames then went over TCP unnoticed.
            self._shm_policy = shm.GarbageCollect(shm.JustAlloc(), shm.Defragment())
        if security is not None and connect and connect_timeout_s is None:
            # An agent keeps trying in the background; say once if nobody let it in.
            check = threading.Timer(
                ALONE_WARNING_S, self._warn_if_alone, args=(UnreachableError(connect, security),)
            )
            check.daemon = True
            check.start()

    def _warn_if_alone(self, why: UnreachableError) -> None:
        if self._closed:
            return
        try:
            alone = not list(self.session.info.peers_zid())
        except Exception:  # closing meanwhile
            return
        if alone:
            log.warning("%s; still trying", why)

    # --- payloads ---------------------------------------------------------

    def zbytes(self, payload: bytes) -> Any:
        """Payload as Zenoh bytes, in shared memory when it is large and SHM is on."""
        if self._shm is None or len(payload) < SHM_THRESHOLD_BYTES:
            return payload
        try:
            buf = self._shm.alloc(len(payload), self._shm_policy)
        except Exception:  # pool exhausted: the network path still delivers
            self.stats.count("shm_fallback")
            return payload
        buf[0 : len(payload)] = payload
        return buf

    # --- declarations ------------------------------------------------------

    def publisher(
        self,
        topic: keys.Topic,
        *,
        compress: bool = False,
        express: bool = True,
        congestion: Literal["drop", "block"] = "drop",
    ) -> Publisher[Any]:
        """A typed publisher; `congestion="drop"` (latest-only topics) or "block" (every sample)."""
        pub: Publisher[Any] = Publisher(
            self, topic, compress=compress, express=express, congestion=congestion
        )
        self._declared.append(pub)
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
        """Decode every sample on `topic` into an inbox (or hand it to `on_message`).

        `on_malformed(reason)`: see `delivery`; by default a bad sample is only counted.
        """
        inbox: Inbox[Any] = Inbox(mode, depth, self.wake)
        handle = delivery(topic, self.stats, on_message or inbox.put, on_malformed)

        def callback(sample: zenoh.Sample) -> None:
            handle(sample.payload.to_bytes())

        sub = self.session.declare_subscriber(keys.key(self.team, topic), callback)
        self._declared.append(sub)
        return inbox

    def publisher_raw(
        self, key_expr: str, schema: str, *, congestion: Literal["drop", "block"] = "block"
    ) -> RawPublisher:
        """A publisher of payloads already encoded (a replay), labelled like a typed one."""
        pub = RawPublisher(self, key_expr, schema, congestion=congestion)
        self._declared.append(pub)
        return pub

    def subscribe_queued(self, key_expr: str, capacity: int) -> Any:
        """Samples on `key_expr` queued by Zenoh itself: no Python callback, so Zenoh's
        thread never waits for the GIL and the link keeps draining while this process is
        busy (a recorder must not make publishers that drop under congestion drop its
        samples). Take them with `try_recv()` (None when empty); when `capacity` samples
        wait, Zenoh waits too. Never block in `recv()` on another thread: undeclaring
        under it aborts the process."""
        sub = self.session.declare_subscriber(key_expr, zenoh.handlers.FifoChannel(capacity))
        self._declared.append(sub)
        return sub

    def subscribe_raw(self, key_expr: str, callback: Callable[[zenoh.Sample], None]) -> Any:
        sub = self.session.declare_subscriber(key_expr, callback)
        self._declared.append(sub)
        return sub

    def declare_token(self, key_expr: str) -> Any:
        token = self.session.liveliness().declare_token(key_expr)
        self._declared.append(token)
        return token

    def declare_queryable(self, key_expr: str, reply: Callable[[], bytes | None]) -> Any:
        """Answer every query on `key_expr` with `reply()` (quick; None: nothing to say)."""

        def on_query(query: zenoh.Query) -> None:
            try:
                payload = reply()
                if payload is not None:
                    query.reply(key_expr, payload)
            except Exception as exc:
                self.stats.dropped(key_expr, "query", f"{type(exc).__name__}: {exc}")

        queryable = self.session.declare_queryable(key_expr, on_query)
        self._declared.append(queryable)
        return queryable

    def get(self, selector: str, timeout_s: float = 1.0) -> Iterator[tuple[str, bytes]]:
        """(key, payload) of every reply to a query, until the timeout."""
        for reply in self.session.get(selector, timeout=timeout_s):
            if reply.ok is not None:
                yield str(reply.ok.key_expr), reply.ok.payload.to_bytes()

    def alive(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        """Keys of the liveliness tokens matching `key_expr` now."""
        found = []
        for reply in self.session.liveliness().get(key_expr, timeout=timeout_s):
            if reply.ok is not None:
                found.append(str(reply.ok.key_expr))
        return found

    # --- lifecycle --------------------------------------------------------

    def close(self) -> None:
        """Undeclare everything, then close the session. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        for resource in reversed(self._declared):
            try:
                resource.undeclare()
            except Exception as exc:  # the session may already be going down
                log.debug("undeclare failed: %s", exc)
        self._declared.clear()
        self.session.close()

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _make_shm_provider(pool_mb: int) -> Any:
    try:
        from zenoh import shm

        provider = shm.ShmProvider.default_backend(pool_mb * 1024 * 1024)
        _prefault(provider)
        return provider
    except Exception as exc:  # no /dev/shm, or too small: the network path still works
        log.warning("shared memory unavailable, frames go over the network: %s", exc)
        return None


def _prefault(provider: Any) -> None:
    """Touch every page of the pool once, so frames never pay first-touch page faults.

    Measured here: copying a 538 kB frame into a fresh pool chunk took ~240 us,
    into a touched one ~60 us.
    """
    chunk = 1 << 20
    zeros = bytes(chunk)
    held: list[Any] = []
    try:
        while len(held) < 4096:
            buf = provider.alloc(chunk)
            buf[0:chunk] = zeros
            held.append(buf)
    except Exception:  # the pool is full: every page has been touched
        pass
    held.clear()
    provider.garbage_collect()
