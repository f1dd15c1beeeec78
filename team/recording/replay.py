"""Replay: a recording's samples back onto the live key space, at their pace or R times it.

The agents cannot tell a replay from the team: the same keys (re-rooted under the
live team's prefix), the same payload bytes, the same encodings. Only samples that
this build can decode are put on the bus; a channel of an unknown schema or version,
a key outside the recorded team, a payload that does not decode, a damaged or cut
file: one line each, and the rest is replayed.

Lock-step (`lockstep="wide/objects"`): after each sample of the key that output
answers (`cam/wide/rgbd`), the replay waits until the live agent has published its
answer for it (`frame_seq` at least the frame's `seq`, as the simulator's own
lock-step does), and the recording's clock stands still meanwhile. The output key
itself is then not replayed: the live agent answers on it.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh

from team import codec, keys
from team.bus import Bus, RawPublisher
from team.messages import RgbdFrame
from team.recording.mcap_file import ROLE_KEY, ChannelInfo, RecordedSample, Recording

# The outputs lock-step can wait for, and the key whose samples each one answers
# (by its `frame_seq`): the wide view publishes P/wide/objects for every frame it takes.
LOCKSTEP_ANSWERS: dict[str, str] = {keys.WIDE_OBJECTS.suffix: keys.CAM_WIDE.suffix}
# How long a lock-step replay waits for the live agent to subscribe before it starts anyway.
SUBSCRIBER_WAIT_S = 60.0
# How long a replay waits for the agents named in `wait_for` to announce themselves.
AGENT_WAIT_S = 600.0


@dataclass(frozen=True, slots=True)
class ReplayOptions:
    # Pace: 1 plays at the recorded pace, 2 twice as fast.
    rate: float = 1.0
    # Key expressions (relative to team/<team>/, or full keys) to replay; empty: all.
    keys: tuple[str, ...] = ()
    # Start again from the beginning at the end, until stopped.
    loop: bool = False
    # An output key to wait for after each sample it answers (see LOCKSTEP_ANSWERS).
    lockstep: str | None = None
    # Wall seconds to wait for one answer before going on without it.
    lockstep_timeout_s: float = 10.0
    # Agents (by name) that must have announced themselves before the first sample: an
    # agent announces itself once set up, so none of the first frames is lost to its start.
    wait_for: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not 0 < self.rate <= 1000:
            raise ValueError("rate must be within (0, 1000]")
        if self.lockstep is not None and self.lockstep not in LOCKSTEP_ANSWERS:
            known = ", ".join(f"{o} (answers {i})" for o, i in LOCKSTEP_ANSWERS.items())
            raise ValueError(f"lock-step cannot wait for {self.lockstep!r}; it knows {known}")
        if not 0 < self.lockstep_timeout_s <= 3600:
            raise ValueError("lockstep_timeout_s must be within (0, 3600]")


@dataclass
class ReplayResult:
    published: Counter[str]
    skipped: Counter[str]
    lockstep_timeouts: int
    passes: int
    seconds: float

    def summary(self) -> str:
        total = sum(self.published.values())
        line = (
            f"replayed {total} samples of {len(self.published)} keys in {self.seconds:.1f} s"
            f" ({self.passes} pass{'es' if self.passes != 1 else ''})"
        )
        skipped = sum(self.skipped.values())
        if skipped:
            line += f"; skipped {skipped}"
        if self.lockstep_timeouts:
            line += f"; {self.lockstep_timeouts} lock-step answers never came"
        return line


@dataclass(frozen=True, slots=True)
class _Route:
    """What to do with a channel's samples: where they go (None: not replayed) and how."""

    suffix: str
    publisher: RawPublisher | None
    decode: Callable[[bytes], Any] | None
    # Not replayed because it cannot be (counted as skipped), not because it was left out.
    unreplayable: bool = False


def message_type(schema: str) -> Any:
    """The message class registered under `schema` in this build, or None."""
    registered = codec.registry.get(schema)
    return None if registered is None else getattr(registered, "cls", None)


class _Acks:
    """The newest `frame_seq` the live agent has answered, and a way to wait for one."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self.newest = -1

    def on_message(self, msg: Any) -> None:
        with self._cond:
            self.newest = max(self.newest, int(msg.frame_seq))
            self._cond.notify_all()

    def reset(self) -> None:
        with self._cond:
            self.newest = -1

    def wait_for(self, seq: int, timeout_s: float, stop: threading.Event) -> bool:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self.newest < seq:
                left = deadline - time.monotonic()
                if left <= 0 or stop.is_set():
                    return False
                self._cond.wait(min(left, 0.1))
        return True


class Replayer:
    """Puts a recording on `bus`; `run()` returns when it is done, stopped or cut short."""

    def __init__(
        self,
        recording: Recording,
        bus: Bus,
        options: ReplayOptions,
        *,
        say: Callable[[str], None],
        stop: threading.Event | None = None,
    ) -> None:
        self.recording = recording
        self.bus = bus
        self.options = options
        self.say = say
        self.stop = stop or threading.Event()
        self._said: set[str] = set()
        recording.on_problem = self._once
        self._routes: dict[int, _Route] = {}
        self._publishers: dict[str, RawPublisher] = {}
        self._recorded_prefix: str | None = None
        self.published: Counter[str] = Counter()
        self.skipped: Counter[str] = Counter()
        self.lockstep_timeouts = 0
        self._acks: _Acks | None = None
        self._answered = LOCKSTEP_ANSWERS.get(options.lockstep or "")
        self._answered_suffix = self._answered or ""
        self._answered_live: set[int] = set()
        self._filters = [self._key_expr(k) for k in options.keys]

    def _once(self, line: str) -> None:
        if line not in self._said:
            self._said.add(line)
            self.say(line)

    def _key_expr(self, expr: str) -> zenoh.KeyExpr:
        full = expr if expr.startswith("team/") else f"{keys.prefix(self.bus.team)}/{expr}"
        try:
            return zenoh.KeyExpr(full)
        except Exception as exc:
            raise ValueError(f"--keys {expr!r} is not a key expression: {exc}") from None

    # --- routing ---------------------------------------------------------------

    def _route(self, channel: ChannelInfo) -> _Route:
        route = self._routes.get(channel.id)
        if route is None:
            route = self._routes[channel.id] = self._new_route(channel)
        return route

    def _new_route(self, channel: ChannelInfo) -> _Route:
        if channel.role != ROLE_KEY:
            return _Route(channel.topic, None, None)  # the recorder's own annotations (episodes)
        prefix = self._recorded_prefix
        if prefix is None:
            prefix = self._recorded_prefix = self._prefix_of(channel.topic)
        if not channel.topic.startswith(prefix + "/"):
            self._once(f"{self.recording.path}: {channel.topic} is outside team {prefix}: skipped")
            return _Route(channel.topic, None, None, unreplayable=True)
        suffix = channel.topic[len(prefix) + 1 :]
        if suffix.startswith("agents/"):
            return _Route(suffix, None, None)
        cls = message_type(channel.schema)
        if cls is None or channel.message_encoding != "msgpack":
            self._once(
                f"{self.recording.path}: {channel.topic} carries {channel.schema!r} "
                f"({channel.message_encoding}), which this build does not know: skipped"
            )
            return _Route(suffix, None, None, unreplayable=True)
        if channel.version != cls.VERSION:
            self._once(
                f"{self.recording.path}: {channel.topic} carries {channel.schema} version "
                f"{channel.version}, this build reads version {cls.VERSION}: skipped"
            )
            return _Route(suffix, None, None, unreplayable=True)
        live_key = f"{keys.prefix(self.bus.team)}/{suffix}"
        if suffix == self.options.lockstep:
            self._once(f"lock-step: not replaying {suffix}, the live agents answer on it")
            return _Route(suffix, None, None)
        if self._filters and not any(f.intersects(zenoh.KeyExpr(live_key)) for f in self._filters):
            return _Route(suffix, None, None)
        publisher = self._publisher(live_key, cls)
        return _Route(suffix, publisher, codec.decoder_for(cls))

    def _prefix_of(self, topic: str) -> str:
        team = self.recording.team
        if team is None:
            parts = topic.split("/")
            team = parts[1] if len(parts) > 2 and parts[0] == "team" else "?"
            self._once(
                f"{self.recording.path}: no recording metadata; taking team {team!r} "
                "from its first key"
            )
        return keys.prefix(team)

    def _publisher(self, live_key: str, cls: Any) -> RawPublisher:
        pub = self._publishers.get(live_key)
        if pub is None:
            frames = cls is RgbdFrame  # latest-only on the live bus too
            pub = self.bus.publisher_raw(
                live_key,
                cls.SCHEMA,
                congestion="drop" if frames else "block",
            )
            self._publishers[live_key] = pub
        return pub

    # --- the replay ------------------------------------------------------------

    def _prepare_lockstep(self) -> None:
        if self.options.lockstep is None or self._answered is None:
            return
        team = self.bus.team
        # LOCKSTEP_ANSWERS names keys of the table: both topics are there.
        topic = keys.topic_for_key(team, f"{keys.prefix(team)}/{self.options.lockstep}")
        answered = keys.topic_for_key(team, f"{keys.prefix(team)}/{self._answered}")
        assert topic is not None and answered is not None
        self._acks = _Acks()
        self.bus.subscribe(topic, mode="latest", on_message=self._acks.on_message)
        self._answered_live = self._recorded_answers(topic)
        pub = self._publisher(keys.key(self.bus.team, answered), answered.type)
        if pub.has_subscribers():
            return
        self.say(f"lock-step: waiting for a subscriber of {self._answered}")
        deadline = time.monotonic() + SUBSCRIBER_WAIT_S
        while not pub.has_subscribers():
            if self.stop.wait(0.1) or time.monotonic() > deadline:
                if not self.stop.is_set():
                    self.say(f"lock-step: no subscriber of {self._answered}; replaying anyway")
                return

    def _recorded_answers(self, output: keys.Topic) -> set[int]:
        """The frames the recorded run's agent answered: only those are replayed, so the live
        agent sees what the recorded one saw (it had skipped frames while busy, or started
        after the first ones). Empty when the recording holds no answers: all are replayed."""
        decode: Callable[[bytes], Any] = codec.decoder_for(output.type)
        answered: set[int] = set()
        frames = 0
        for sample in self.recording.samples():
            topic = sample.channel.topic
            if topic.endswith("/" + self._answered_suffix):
                frames += 1
            if sample.channel.role != ROLE_KEY or not topic.endswith("/" + output.suffix):
                continue
            try:
                answered.add(int(decode(sample.payload).frame_seq))
            except codec.DecodeError:
                continue  # the replay itself says so, once
        if answered:
            self.say(
                f"lock-step: replaying the {len(answered)} frames of {self._answered_suffix} "
                f"that {output.suffix} answered in the recording (of {frames})"
            )
        else:
            self.say(f"lock-step: the recording holds no {output.suffix}; replaying every frame")
        return answered

    def _wait_for_agents(self) -> None:
        names = self.options.wait_for
        if not names:
            return
        token = keys.agent_token(self.bus.team, "")
        missing = set(names)
        self.say(f"waiting for {', '.join(sorted(missing))} to announce themselves")
        deadline = time.monotonic() + AGENT_WAIT_S
        while not self.stop.is_set():
            missing -= {k[len(token) :] for k in self.bus.alive(f"{token}*", timeout_s=0.5)}
            if not missing:
                return
            if time.monotonic() > deadline:
                self.say(f"{', '.join(sorted(missing))} never announced; replaying anyway")
                return
            self.stop.wait(0.5)

    def run(self) -> ReplayResult:
        started = time.monotonic()
        self._wait_for_agents()
        self._prepare_lockstep()
        passes = 0
        while not self.stop.is_set():
            passes += 1
            played = self._one_pass()
            if not self.options.loop or played == 0:
                break
            if self._acks is not None:
                self._acks.reset()  # the next pass's frames count again from the start
        return ReplayResult(
            self.published,
            self.skipped,
            self.lockstep_timeouts,
            passes,
            time.monotonic() - started,
        )

    def _one_pass(self) -> int:
        rate = self.options.rate
        start_wall: float | None = None
        start_log = 0
        paused = 0.0  # wall seconds the recording's clock stood still (lock-step waits)
        played = 0
        for sample in self.recording.samples():
            if self.stop.is_set():
                break
            route = self._route(sample.channel)
            if route.publisher is None or route.decode is None:
                if route.unreplayable:
                    self.skipped[route.suffix] += 1
                continue
            msg = self._decoded(sample, route)
            if msg is None:
                continue
            frame = self._acks is not None and route.suffix == self._answered
            if frame and self._answered_live and int(msg.seq) not in self._answered_live:
                self.skipped[route.suffix] += 1
                continue
            if start_wall is None:
                start_wall, start_log = time.monotonic(), sample.log_time_ns
            due = start_wall + paused + (sample.log_time_ns - start_log) / 1e9 / rate
            delay = due - time.monotonic()
            if delay > 0 and self.stop.wait(delay):
                break
            route.publisher.put(sample.payload)
            self.published[route.suffix] += 1
            played += 1
            if frame:
                waited = self._await_answer(msg)
                paused += waited
        return played

    def _decoded(self, sample: RecordedSample, route: _Route) -> Any:
        assert route.decode is not None
        try:
            return route.decode(sample.payload)
        except codec.DecodeError as exc:
            self.skipped[route.suffix] += 1
            self._once(
                f"{self.recording.path}: samples of {sample.channel.topic} that do not decode "
                f"are skipped (first: {exc})"
            )
            return None

    def _await_answer(self, msg: Any) -> float:
        assert self._acks is not None
        began = time.monotonic()
        answered = self._acks.wait_for(int(msg.seq), self.options.lockstep_timeout_s, self.stop)
        if not answered and not self.stop.is_set():
            self.lockstep_timeouts += 1
            self.say(
                f"lock-step: no {self.options.lockstep} for {self._answered} seq {msg.seq} "
                f"within {self.options.lockstep_timeout_s:g} s; going on"
            )
        return time.monotonic() - began
