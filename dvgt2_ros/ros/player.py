# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Play a rosbag2 (MCAP or sqlite3) through rclpy: a ``ros2 bag play`` for pip-only Jazzy.

The bag is read with ``dvgt2_ros.bag.reader`` (rosbags' AnyReader; a bad bag is one BagError)
and every message is published as the
serialised CDR bytes stored in the bag (``Publisher.publish(bytes)`` takes rclpy's
``publish_raw`` path), so nothing is deserialised. Message classes come from the local
interface packages (``'pkg/msg/Type'`` -> ``importlib.import_module('pkg.msg').Type``); topics
whose type is not importable here (``tf2_msgs`` is not in the pip wheels) are skipped and
listed in ``BagPlayer.skipped``.

Timing: a message stamped ``t`` (bag receive time, ns) is published ``(t - t0) / rate`` wall
seconds after the pass started, ``t0`` being the bag start plus the start offset. The player
sleeps (``threading.Event.wait``) until then; it never busy-spins. ``/clock``
(rosgraph_msgs/Clock) carries the message time immediately before each message, plus a
periodic tick between messages (40 Hz by default, like ``ros2 bag play --clock``), so nodes
with ``use_sim_time`` follow bag time. A bag's own ``/clock`` topic is not replayed while the
player publishes the clock. When looping, ``/clock`` jumps back at the start of every pass.

Closed-loop pacing (``--pace-topic``, off by default): for evaluating a node on a bag without
drops, each message of the pace topic (the first camera of every input set) after the first is
held until the node has published as many results (``--pace-result``, default
/dvgt2/trajectory) as pace messages were published, i.e. until it has finished the previous
set, or until ``--pace-timeout``; every PACE_RESEND_S of a hold the awaited set is published
again (a message the node missed completes it; a copy it had is discarded by its synchroniser
as not newer). A hold shifts the rest of the schedule (bag time pauses, no
/clock ticks); a node that keeps up is never held. The result topic must have a publisher
(``BagError`` if it has none for ``wait_timeout`` seconds, so a dead node fails fast). Normal
playback (real time, late frames dropped by the node and counted) stays the default.

Recording (``--record DIR --record-topics T ...``): what arrives on the given topics while the
bag plays is written to a new bag (the raw CDR bytes, logged at the bag time of the last played
message, offered QoS reliable/volatile), e.g. the node's outputs for ``render_results``.

QoS per topic: the profiles the bag recorded (``offered_qos_profiles``), merged so that the
replay offers the strongest of them (RELIABLE if any was reliable, TRANSIENT_LOCAL if any was);
without recorded profiles ``/tf_static`` is RELIABLE/TRANSIENT_LOCAL depth 1 and every other
topic RELIABLE/VOLATILE with the default depth (``--qos-depth``, 10). ``/clock`` is published
RELIABLE/VOLATILE depth 1, which matches both rclpy's time source (BEST_EFFORT depth 1) and
reliable subscribers.

Command line: ``play_bag BAG [--rate R] [--loop] [--topics T ...] [--remap OLD:=NEW] ...``
(see ``--help``); library: ``BagPlayer(node, bag, PlayOptions(...)).play()``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import importlib
import itertools
import math
from pathlib import Path
import sys
import threading
import time
from typing import Callable, Mapping, Optional, Sequence

from dvgt2_ros.bag.errors import BagError
from dvgt2_ros.bag.reader import open_bag, read_messages
from dvgt2_ros.bag.topics import TF_STATIC
from dvgt2_ros.bag.writer import BagWriter
from dvgt2_ros.cli import run_main, Terminated
from dvgt2_ros.geometry import NS_PER_S, ns_to_stamp
import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import InvalidTopicNameException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.validate_topic_name import validate_topic_name
from rosbags.interfaces import ConnectionExtRosbag2, QosDurability, QosHistory, QosReliability
from rosgraph_msgs.msg import Clock
from tqdm import tqdm

CLOCK_TOPIC = '/clock'
DEFAULT_CLOCK_HZ = 40.0
DEFAULT_QOS_DEPTH = 10
DEFAULT_WAIT_TIMEOUT = 30.0
DEFAULT_WAIT_ACKED = 5.0      # the command line's default; the library does not wait
DEFAULT_PACE_RESULT = '/dvgt2/trajectory'
DEFAULT_PACE_TIMEOUT = 30.0
DEFAULT_RECORD_GRACE = 1.0
NODE_NAME = 'play_bag'
#: How long (s) the paced result topic may have no publisher before the player gives up.
PACE_PUBLISHER_GONE_S = 2.0
#: While held, the set awaited is published again this often (s): a message the node missed
#: (e.g. sent before its subscription had matched the player) completes the set, and a copy
#: it did get is discarded by its synchroniser as not newer than the one it has.
PACE_RESEND_S = 5.0

# Longest single sleep: how quickly a shut-down context (SIGINT/SIGTERM) is noticed.
_POLL_S = 0.1
# A periodic /clock tick this close (s) before a message is dropped (the message's own clock).
_TICK_EPS_S = 1e-6


@dataclass(frozen=True)
class PlayOptions:
    """How to play a bag; the defaults equal a plain ``play_bag BAG``.

    Attributes:
        rate: playback speed factor (> 0); 2.0 plays twice as fast as recorded.
        loop: start again from the start offset after the last message, until stopped.
        start_offset: seconds into the bag (from its first message) where playback starts.
        topics: bag topics to play (empty: every topic with an importable type).
        remap: published name per bag topic ({'/old': '/new'}).
        delay: wall seconds to sleep before the first message (after waiting for subscribers).
        clock: publish /clock (message time before every message, plus periodic ticks).
        clock_hz: periodic /clock ticks per wall second between messages; 0 disables the ticks.
        wait_for_subscribers: before playing, wait until the first played topic has this many
            subscribers (0: do not wait).
        wait_all_topics: wait for those subscribers on every played topic, not only the first
            (for a node that needs all of them from the first message on, e.g. when pacing).
        wait_timeout: seconds to wait for those subscribers before giving up (BagError).
        qos_depth: history depth for topics the bag recorded no QoS for.
        wait_acked: after the last message, wait up to this many seconds until reliable
            subscribers acknowledged everything (like ``ros2 bag play --wait-for-all-acked``;
            acknowledgements come with DDS heartbeats, so this can take seconds); 0: no wait.
        pace_topic: closed-loop pacing (see the module docstring): the bag topic whose every
            message starts a new input set; empty: normal timed playback.
        pace_result: the topic with one message per processed set (after remapping rules of
            the graph, e.g. /dvgt2/trajectory).
        pace_timeout: longest wait (wall s) for a result before the next set goes out anyway.
        pace_strict: a pace timeout is an error (BagError) instead of a counted warning.
        record: write the messages arriving on ``record_topics`` into this new bag folder.
        record_topics: topics to record (their types are taken from the graph).
        record_grace: after the last message (and the last paced result), keep recording this
            many wall seconds for messages still in flight.
        overwrite: replace an existing ``record`` bag.
    """

    rate: float = 1.0
    loop: bool = False
    start_offset: float = 0.0
    topics: Sequence[str] = ()
    remap: Mapping[str, str] = field(default_factory=dict)
    delay: float = 0.0
    clock: bool = True
    clock_hz: float = DEFAULT_CLOCK_HZ
    wait_for_subscribers: int = 0
    wait_all_topics: bool = False
    wait_timeout: float = DEFAULT_WAIT_TIMEOUT
    qos_depth: int = DEFAULT_QOS_DEPTH
    wait_acked: float = 0.0
    pace_topic: str = ''
    pace_result: str = DEFAULT_PACE_RESULT
    pace_timeout: float = DEFAULT_PACE_TIMEOUT
    pace_strict: bool = False
    record: Optional[Path] = None
    record_topics: Sequence[str] = ()
    record_grace: float = DEFAULT_RECORD_GRACE
    overwrite: bool = False

    def validate(self) -> None:
        """Check the value ranges.

        Raises:
            BagError: a value is out of range; the message names option and value.

        """
        checks = (
            ('rate', self.rate, math.isfinite(self.rate) and self.rate > 0, 'a number > 0'),
            ('start_offset', self.start_offset,
             math.isfinite(self.start_offset) and self.start_offset >= 0, 'seconds >= 0'),
            ('delay', self.delay, math.isfinite(self.delay) and self.delay >= 0, 'seconds >= 0'),
            ('clock_hz', self.clock_hz, math.isfinite(self.clock_hz) and self.clock_hz >= 0,
             'a frequency >= 0'),
            ('wait_for_subscribers', self.wait_for_subscribers, self.wait_for_subscribers >= 0,
             'a count >= 0'),
            ('wait_timeout', self.wait_timeout,
             math.isfinite(self.wait_timeout) and self.wait_timeout > 0, 'seconds > 0'),
            ('qos_depth', self.qos_depth, self.qos_depth >= 1, 'a depth >= 1'),
            ('wait_acked', self.wait_acked, math.isfinite(self.wait_acked)
             and self.wait_acked >= 0, 'seconds >= 0'),
            ('pace_timeout', self.pace_timeout,
             math.isfinite(self.pace_timeout) and self.pace_timeout > 0, 'seconds > 0'),
            ('record_grace', self.record_grace,
             math.isfinite(self.record_grace) and self.record_grace >= 0, 'seconds >= 0'),
        )
        for name, value, ok, expected in checks:
            if not ok:
                raise BagError(f'{name} must be {expected}, got {value!r}')
        for name in (self.pace_result, *self.record_topics):
            try:
                validate_topic_name(name)
            except InvalidTopicNameException as err:
                reason = str(err).splitlines()[0].rstrip(':')
                raise BagError(f'bad topic name {name!r}: {reason}') from None
        if bool(self.record) != bool(self.record_topics):
            raise BagError('--record and --record-topics go together (got record '
                           f'{None if self.record is None else str(self.record)!r}, topics '
                           f'{list(self.record_topics)!r})')


@dataclass(frozen=True)
class TopicPlan:
    """One bag topic that will be published.

    Attributes:
        topic: name in the bag.
        output: name it is published under (after remapping).
        msgtype: ROS type name, 'pkg/msg/Type'.
        msg_class: the rclpy message class of msgtype.
        qos: the publisher's QoS profile.
        count: messages of the topic in the bag.
    """

    topic: str
    output: str
    msgtype: str
    msg_class: type
    qos: QoSProfile
    count: int


@dataclass(frozen=True)
class PlaybackPlan:
    """What a bag and a set of options amount to; built by ``plan_playback`` (no rclpy needed).

    Attributes:
        bag: the bag directory (or file) path.
        topics: the played topics, in selection order (--topics order, else bag name order).
        skipped: bag topic -> message type, for selected topics whose type is not importable.
        excluded: selected bag topics that are not played for another reason (the bag's own
            /clock while the player publishes the clock).
        start_ns: bag time of the start offset, t0 (ns).
        end_ns: bag time just after the last message (ns).
        options: the validated options.
    """

    bag: Path
    topics: tuple[TopicPlan, ...]
    skipped: Mapping[str, str]
    excluded: tuple[str, ...]
    start_ns: int
    end_ns: int
    options: PlayOptions

    @property
    def duration_s(self) -> float:
        """Bag seconds from the start offset to the end of the bag."""
        return max(0, self.end_ns - self.start_ns) / NS_PER_S


@dataclass
class PlayStats:
    """Counts returned by ``BagPlayer.play``.

    Attributes:
        published: messages published per output topic (all passes).
        clock: /clock messages published.
        passes: passes completed (a pass = start offset to the last message).
        wall_s: wall seconds spent playing (from the first pass start, delay excluded).
        stopped: playback ended early through ``BagPlayer.stop``.
        paced_results: results received on the pace result topic while playing.
        pace_holds: pace messages that had to wait for a result.
        pace_timeouts: pace waits that ended by timeout (a result never came).
        held_s: wall seconds spent holding for results.
        pace_resends: times the awaited set was published again during a hold.
        recorded: messages recorded per topic.
    """

    published: dict[str, int] = field(default_factory=dict)
    clock: int = 0
    passes: int = 0
    wall_s: float = 0.0
    stopped: bool = False
    paced_results: int = 0
    pace_holds: int = 0
    pace_timeouts: int = 0
    held_s: float = 0.0
    pace_resends: int = 0
    recorded: dict[str, int] = field(default_factory=dict)

    @property
    def total(self) -> int:
        """All messages published (without /clock)."""
        return sum(self.published.values())


@dataclass(frozen=True)
class PlayProgress:
    """Where playback stands; passed to the ``progress`` callback after every message.

    Attributes:
        pass_index: 0 for the first pass, 1 for the first repetition, ...
        position_s: bag seconds since the start offset of the last published message.
        duration_s: bag seconds from the start offset to the end of the bag.
        published: messages published so far (all passes).
    """

    pass_index: int
    position_s: float
    duration_s: float
    published: int


def parse_remap(spec: str) -> tuple[str, str]:
    """Split an ``OLD:=NEW`` remapping into its names.

    Raises:
        BagError: the spec is not of the form OLD:=NEW with two non-empty names.

    """
    old, sep, new = spec.partition(':=')
    if not sep or not old.strip() or not new.strip() or ':=' in new:
        raise BagError(f'bad remapping {spec!r}: expected OLD:=NEW, e.g. /chatter:=/talk')
    return _absolute(old.strip()), new.strip()


def message_class(msgtype: str) -> Optional[type]:
    """Return the rclpy message class of a 'pkg/msg/Type' name (None if not importable here)."""
    parts = msgtype.split('/')
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        return None
    package, _, name = parts
    try:
        module = importlib.import_module(f'{package}.msg')
    except ImportError:
        return None
    cls = getattr(module, name, None)
    if not isinstance(cls, type) or not hasattr(cls, 'get_fields_and_field_types'):
        return None
    return cls


def qos_from_offers(topic: str, offers: Sequence[object], default_depth: int) -> QoSProfile:
    """Choose the publisher QoS that replays a topic recorded with ``offers`` (rosbags ``Qos``).

    Several recorded publishers are merged into the strongest offer, which every subscriber
    that matched one of them also matches: RELIABLE if any offer is reliable (or unknown),
    TRANSIENT_LOCAL if any is transient-local, the largest KEEP_LAST depth. Deadline, lifespan
    and liveliness are not replayed. Without offers, /tf_static is RELIABLE/TRANSIENT_LOCAL
    depth 1 and everything else RELIABLE/VOLATILE ``default_depth``.
    """
    if not offers:
        if topic == TF_STATIC:
            return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=default_depth,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    best_effort_only = all(q.reliability == QosReliability.BEST_EFFORT for q in offers)
    latched = any(q.durability == QosDurability.TRANSIENT_LOCAL for q in offers)
    depths = [q.depth for q in offers if q.history == QosHistory.KEEP_LAST and q.depth > 0]
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(depths) if depths else default_depth,
        reliability=(ReliabilityPolicy.BEST_EFFORT if best_effort_only
                     else ReliabilityPolicy.RELIABLE),
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def plan_playback(bag: Path | str, options: Optional[PlayOptions] = None) -> PlaybackPlan:
    """Check a bag against the options and work out topics, names, types and QoS.

    Opens the bag's metadata only; needs no rclpy context.

    Raises:
        BagError: missing or unreadable bag, ROS 1 bag, bad option value, a --topics or
            --remap name that is not in the bag, conflicting remappings, nothing to play.

    """
    options = options or PlayOptions()
    options.validate()
    path = Path(bag)
    if not path.exists():
        raise BagError(f'bag {str(path)!r} does not exist')
    if path.suffix == '.bag':
        raise BagError(f'{str(path)!r} is a ROS 1 bag; convert it first (rosbags-convert)')
    with open_bag(path) as reader:
        infos = reader.topics
        if not infos:
            raise BagError(f'bag {str(path)!r} contains no topics')
        start_ns, end_ns = reader.start_time, reader.end_time

    selected = [_absolute(t) for t in options.topics] or sorted(infos)
    for name in selected:
        if name not in infos:
            raise BagError(f'topic {name!r} is not in bag {str(path)!r} '
                           f'(it has {", ".join(sorted(infos))})')
    remap = {_absolute(old): new for old, new in options.remap.items()}
    for old, new in remap.items():
        if old not in infos:
            raise BagError(f'remapped topic {old!r} is not in bag {str(path)!r} '
                           f'(it has {", ".join(sorted(infos))})')
        try:
            validate_topic_name(new)
        except InvalidTopicNameException as err:
            reason = str(err).splitlines()[0].rstrip(':')
            raise BagError(f'bad remapping target {new!r} for {old!r}: {reason}') from None

    plans, skipped, excluded, outputs = [], {}, [], {}
    for name in dict.fromkeys(selected):
        info = infos[name]
        types = sorted({c.msgtype for c in info.connections})
        if len(types) != 1:
            raise BagError(f'topic {name!r} has several message types in the bag: {types!r}')
        msgtype = types[0]
        if options.clock and name == CLOCK_TOPIC:
            excluded.append(name)
            continue
        cls = message_class(msgtype)
        if cls is None:
            skipped[name] = msgtype
            continue
        output = remap.get(name, name)
        if options.clock and output == CLOCK_TOPIC:
            raise BagError(f'topic {name!r} is remapped onto {CLOCK_TOPIC!r}, which the player '
                           'publishes itself (use --no-clock)')
        if outputs.setdefault(output, msgtype) != msgtype:
            raise BagError(f'remapping puts {outputs[output]!r} and {msgtype!r} on one topic '
                           f'{output!r}')
        offers = [q for c in info.connections if isinstance(c.ext, ConnectionExtRosbag2)
                  for q in c.ext.offered_qos_profiles]
        plans.append(TopicPlan(name, output, msgtype, cls,
                               qos_from_offers(name, offers, options.qos_depth), info.msgcount))
    if not plans:
        raise BagError(f'nothing to play in bag {str(path)!r}: no selected topic has an '
                       f'importable message type (skipped {skipped!r})')
    if options.pace_topic and _absolute(options.pace_topic) not in {t.topic for t in plans}:
        raise BagError(f'pace topic {options.pace_topic!r} is not a played topic of '
                       f'{str(path)!r} (played: {", ".join(t.topic for t in plans)})')

    t0 = start_ns + round(options.start_offset * NS_PER_S)
    if t0 >= end_ns:
        raise BagError(f'start offset {options.start_offset!r} s is beyond the end of the bag '
                       f'({(end_ns - start_ns) / NS_PER_S:.3f} s long)')
    return PlaybackPlan(path, tuple(plans), skipped, tuple(excluded), t0, end_ns, options)


class _Listener:
    """The player's own subscriptions (pace results, recording), spun on a thread of their own.

    A separate node and executor, so the caller's node needs no spinning and may be spun by
    the caller's executor at the same time.
    """

    def __init__(self, node: Node, options: PlayOptions):
        self.options = options
        self.node = Node(f'{node.get_name()}_listener', context=node.context,
                         start_parameter_services=False)
        self.condition = threading.Condition()
        self.results = 0
        self.bag_now_ns = 0
        self.writer: Optional[BagWriter] = None
        self.recorded: dict[str, int] = {}
        self.subscriptions: list = []
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, name='play_bag-listener', daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass

    def topic_type(self, topic: str, timeout: float, stop: threading.Event) -> str:
        """Wait until `topic` appears in the graph; return its one type ('pkg/msg/Type').

        Raises:
            BagError: the topic did not appear within `timeout`, or it has several types.
        """
        deadline = time.monotonic() + timeout
        while True:
            types = dict(self.node.get_topic_names_and_types()).get(topic)
            if types:
                if len(types) > 1:
                    raise BagError(f'topic {topic!r} has several types in the graph: {types!r}')
                return types[0]
            if time.monotonic() >= deadline or stop.wait(0.05):
                raise BagError(f'no publisher of {topic!r} appeared within {timeout:g} s (is '
                               'the node running?)')

    def wait_matched(self, timeout: float, stop: threading.Event) -> None:
        """Wait until every subscription has matched a publisher.

        A result sent before the match would be lost, and a pace hold would wait for it in vain.

        Raises:
            BagError: a subscription has no publisher after `timeout` seconds.
        """
        deadline = time.monotonic() + timeout
        while True:
            missing = [sub.topic_name for sub in self.subscriptions
                       if sub.get_publisher_count() < 1]
            if not missing:
                return
            if time.monotonic() >= deadline or stop.wait(0.05):
                raise BagError(f'no publisher matched the subscription of {missing[0]!r} '
                               f'within {timeout:g} s')

    def subscribe_results(self, topic: str, msg_class: type) -> None:
        """Count the messages on the pace result topic."""
        def on_result(_raw) -> None:
            with self.condition:
                self.results += 1
                self.condition.notify_all()
        self.subscriptions.append(self.node.create_subscription(
            msg_class, topic, on_result, _reliable(100), raw=True))

    def start_recording(self, topics: dict[str, tuple[str, type]]) -> None:
        """Open the record bag and subscribe every topic ({topic: (msgtype, class)})."""
        options = self.options
        self.writer = BagWriter(options.record, overwrite=options.overwrite,
                                latched_topics=()).start()
        for topic, (msgtype, msg_class) in topics.items():
            self.recorded[topic] = 0
            self.subscriptions.append(self.node.create_subscription(
                msg_class, topic, lambda raw, t=topic, m=msgtype: self._record(t, m, raw),
                _reliable(100), raw=True))

    def _record(self, topic: str, msgtype: str, raw: bytes) -> None:
        with self.condition:
            if self.writer is None:
                return
            self.writer.write_raw(topic, msgtype, raw, self.bag_now_ns)
            self.recorded[topic] += 1

    def finish_recording(self, ok: bool) -> None:
        """Close (ok) or abort the record bag."""
        with self.condition:
            writer, self.writer = self.writer, None
        if writer is None:
            return
        if ok:
            writer.close()
        else:
            writer.abort()

    def close(self) -> None:
        """Stop spinning and destroy the listener node (aborting an unfinished recording)."""
        self.finish_recording(ok=False)
        self.executor.shutdown(timeout_sec=2)
        self.node.destroy_node()
        self.thread.join(timeout=2)


def _reliable(depth: int) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


class BagPlayer:
    """Publishes a rosbag2 through an rclpy node, honouring the bag timestamps.

    The constructor validates bag and options and creates the publishers (so discovery starts
    at once); ``play()`` blocks until the bag is played (or forever with ``loop``) and returns
    a ``PlayStats``. ``stop()`` may be called from another thread. The node does not need to be
    spun (pacing and recording use a listener node of their own). Nothing is logged: see
    ``skipped`` / ``plan.excluded`` for topics left out.

    Args:
        node: the node that owns the publishers.
        bag: bag folder or file.
        options: see PlayOptions.
        monotonic: the clock of the schedule (tests pass a simulated one).
        wait: ``wait(seconds) -> stopped``: sleeps up to `seconds` (tests pass a simulated
            one); default: waits on the stop event.
    """

    def __init__(self, node: Node, bag: Path | str, options: Optional[PlayOptions] = None, *,
                 monotonic: Optional[Callable[[], float]] = None,
                 wait: Optional[Callable[[float], bool]] = None):
        """Plan the playback of ``bag`` and create one publisher per played output topic.

        Raises:
            BagError: as ``plan_playback``.

        """
        self._node = node
        self.plan = plan_playback(bag, options)
        self.options = self.plan.options
        self._stop = threading.Event()
        self._monotonic = monotonic or time.monotonic
        self._wait = wait or self._stop.wait
        self._publishers = {}
        for topic in self.plan.topics:
            if topic.output not in self._publishers:
                self._publishers[topic.output] = node.create_publisher(
                    topic.msg_class, topic.output, topic.qos)
        self._clock_pub = None
        if self.options.clock:
            self._clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, _reliable(1))
        self._last_clock: Optional[int] = None
        self._pace_topic = _absolute(self.options.pace_topic) if self.options.pace_topic else ''
        self._pass_sets = 0
        self._results_base = 0
        self._set_messages: list = []   # (publisher, bytes) of the set being awaited
        self._listener: Optional[_Listener] = None
        if self._pace_topic or self.options.record:
            self._listener = _Listener(node, self.options)
        # Counts of the current or last play(), updated live (readable after an interruption).
        self.stats = PlayStats(published=dict.fromkeys(self._publishers, 0))

    @property
    def skipped(self) -> Mapping[str, str]:
        """Map selected bag topics skipped as not importable here to their message types."""
        return self.plan.skipped

    @property
    def outputs(self) -> tuple[str, ...]:
        """Return the published topic names (after remapping) in play order, without /clock."""
        return tuple(self._publishers)

    def qos(self, output: str) -> QoSProfile:
        """Return the QoS profile of the publisher of an output topic."""
        return self._publishers[output].qos_profile

    def subscription_count(self, output: str) -> int:
        """Count the matched subscriptions of an output topic's publisher (or of /clock)."""
        if output == CLOCK_TOPIC and self._clock_pub is not None:
            return self._clock_pub.get_subscription_count()
        return self._publishers[output].get_subscription_count()

    def wait_for_subscribers(self, count: int, timeout: float,
                             outputs: Optional[Sequence[str]] = None) -> bool:
        """Wait until each of ``outputs`` (default: the first played topic) has ``count`` matches.

        Returns:
            True when reached, False after ``timeout`` seconds or when stopped.

        Raises:
            ExternalShutdownException: the rclpy context was shut down (SIGINT/SIGTERM).

        """
        outputs = list(outputs) if outputs is not None else [self.outputs[0]]
        deadline = time.monotonic() + timeout
        while True:
            self._check_context()
            if all(self.subscription_count(o) >= count for o in outputs):
                return True
            remaining = deadline - time.monotonic()
            if remaining <= 0 or self._stop.wait(min(0.05, remaining)):
                return False

    def wait_for_acked(self, timeout: float) -> bool:
        """Wait until reliable subscribers acknowledged every published message.

        DDS readers acknowledge on the writer's heartbeats (every few seconds), so this can
        take that long; a process that exits right after publishing may otherwise lose its
        last messages. Returns early (False) when stopped or when the context shuts down.

        Returns:
            True if everything was acknowledged within ``timeout`` seconds.

        """
        deadline = time.monotonic() + timeout
        pending = [*self._publishers.values(), *([self._clock_pub] if self._clock_pub else [])]
        while True:
            if not self._node.context.ok():
                return False
            pending = [p for p in pending if not p.wait_for_all_acked(Duration(seconds=0))]
            remaining = deadline - time.monotonic()
            if not pending:
                return True
            if remaining <= 0 or self._stop.wait(min(0.05, remaining)):
                return False

    def stop(self) -> None:
        """Ask a running ``play()`` to return after the current message (thread-safe)."""
        self._stop.set()

    def play(self, progress: Optional[Callable[[PlayProgress], None]] = None) -> PlayStats:
        """Wait for subscribers and the delay, then publish the bag (every pass when looping).

        Args:
            progress: called after every published message (keep it cheap).

        Returns:
            The counts; ``stopped`` tells whether ``stop()`` ended it early.

        Raises:
            BagError: the subscribers (or, when pacing or recording, the result and record
                topics) did not appear within ``wait_timeout``, a strict pace timed out, the
                paced node vanished, or the bag could not be read.
            ExternalShutdownException: the rclpy context was shut down (SIGINT/SIGTERM).

        """
        self._stop.clear()
        opts = self.options
        stats = self.stats = PlayStats(published=dict.fromkeys(self.outputs, 0))
        if opts.wait_for_subscribers > 0:
            waited = list(self.outputs) if opts.wait_all_topics else [self.outputs[0]]
            if not self.wait_for_subscribers(opts.wait_for_subscribers, opts.wait_timeout,
                                             waited):
                if self._stop.is_set():
                    stats.stopped = True
                    return stats
                short = [o for o in waited
                         if self.subscription_count(o) < opts.wait_for_subscribers]
                raise BagError(
                    f'timed out after {opts.wait_timeout:g} s waiting for '
                    f'{opts.wait_for_subscribers} subscriber(s) on {short[0]!r} '
                    f'(have {self.subscription_count(short[0])})')
        recorded_ok = False
        try:
            self._start_listening()
            if opts.delay > 0 and self._sleep_until(self._monotonic() + opts.delay):
                stats.stopped = True
                return stats
            self._play_passes(stats, progress)
            if self._pace_topic and not self._stop.is_set():
                self._await_results(stats, final=True)
            if opts.wait_acked > 0:
                self.wait_for_acked(opts.wait_acked)
            if self._listener is not None and self._listener.writer is not None:
                self._sleep_until(self._monotonic() + opts.record_grace)
            recorded_ok = True
        finally:
            if self._listener is not None:
                stats.paced_results = self._listener.results
                stats.recorded = dict(self._listener.recorded)
                self._listener.finish_recording(recorded_ok)
        return stats

    def destroy(self) -> None:
        """Destroy the publishers (the node stays; call before ``node.destroy_node()``)."""
        if self._listener is not None:
            self._listener.close()
            self._listener = None
        for pub in self._publishers.values():
            self._node.destroy_publisher(pub)
        self._publishers = {}
        if self._clock_pub is not None:
            self._node.destroy_publisher(self._clock_pub)
            self._clock_pub = None

    # -- internals ---------------------------------------------------------------------------

    def _start_listening(self) -> None:
        """Subscribe the pace result and the record topics (types from the graph)."""
        listener, opts = self._listener, self.options
        if listener is None:
            return
        with listener.condition:
            listener.results = 0
        if self._pace_topic:
            msgtype = listener.topic_type(opts.pace_result, opts.wait_timeout, self._stop)
            listener.subscribe_results(opts.pace_result, self._class_of(opts.pace_result,
                                                                        msgtype))
        if opts.record:
            topics = {}
            for topic in dict.fromkeys(opts.record_topics):
                msgtype = listener.topic_type(topic, opts.wait_timeout, self._stop)
                topics[topic] = (msgtype, self._class_of(topic, msgtype))
            listener.start_recording(topics)
        listener.wait_matched(opts.wait_timeout, self._stop)

    @staticmethod
    def _class_of(topic: str, msgtype: str) -> type:
        cls = message_class(msgtype)
        if cls is None:
            raise BagError(f'topic {topic!r} has type {msgtype!r}, which is not importable here')
        return cls

    def _play_passes(self, stats: PlayStats, progress) -> None:
        by_topic = {t.topic: self._publishers[t.output] for t in self.plan.topics}
        output_of = {t.topic: t.output for t in self.plan.topics}
        began = self._monotonic()
        try:
            with open_bag(self.plan.bag) as reader:
                connections = [c for c in reader.connections if c.topic in by_topic]
                for pass_index in itertools.count():
                    played = self._play_pass(reader, connections, by_topic, output_of,
                                             pass_index, stats, progress)
                    if self._stop.is_set():
                        stats.stopped = True
                        break
                    stats.passes += 1
                    if not self.options.loop or played == 0:
                        break
        finally:
            stats.wall_s = self._monotonic() - began

    def _play_pass(self, reader, connections, by_topic, output_of, pass_index, stats, progress):
        """Publish one pass from t0 to the last message; returns the messages published."""
        t0, rate = self.plan.start_ns, self.options.rate
        period = 1.0 / self.options.clock_hz if self._clock_pub and self.options.clock_hz else 0
        origin = self._monotonic()
        self._last_clock = None
        self._publish_clock(t0, stats)   # /clock jumps to the start of the pass
        next_tick = origin + period
        played = 0
        sets = self._pass_sets = 0     # pace-topic messages published in this pass
        self._set_messages = []
        if self._listener is not None:
            with self._listener.condition:
                self._results_base = self._listener.results
        for conn, stamp, raw in read_messages(reader, self.plan.bag, connections, start=t0):
            if conn.topic == self._pace_topic:
                if sets:
                    held = self._await_results(stats, needed=sets)
                    if self._stop.is_set():
                        return played
                    # what the node had to have is in; what follows may have to be resent
                    self._set_messages = []
                    # a hold pauses bag time: what was due during it moves by the overrun
                    late = self._monotonic() - (origin + (stamp - t0) / rate / NS_PER_S)
                    if held and late > 0:
                        origin += late
                        next_tick += late
                sets += 1
                self._pass_sets = sets
            due = origin + (stamp - t0) / rate / NS_PER_S
            while True:
                now = self._monotonic()
                if period and now >= next_tick:
                    # a tick strictly between messages: one that would fall on (or, by float
                    # rounding, a hair before) the message is the message's own clock
                    if now < due - _TICK_EPS_S:
                        bag_now = t0 + int((now - origin) * rate * NS_PER_S)
                        self._publish_clock(min(bag_now, stamp), stats)
                    next_tick += period
                    if next_tick <= now:   # fell behind (loaded machine): no burst of ticks
                        next_tick = now + period
                    continue
                if now >= due:
                    break
                if self._sleep_until(min(due, next_tick) if period else due):
                    return played
            self._check_context()
            self._publish_clock(stamp, stats)
            if self._listener is not None:
                self._listener.bag_now_ns = stamp
            by_topic[conn.topic].publish(bytes(raw))
            if self._pace_topic:
                self._set_messages.append((by_topic[conn.topic], bytes(raw)))
            stats.published[output_of[conn.topic]] += 1
            played += 1
            if progress is not None:
                progress(PlayProgress(pass_index, (stamp - t0) / NS_PER_S, self.plan.duration_s,
                                      stats.total))
            if self._stop.is_set():
                return played
        return played

    def _await_results(self, stats: PlayStats, needed: int = 0, final: bool = False) -> bool:
        """Hold until the pace result topic delivered `needed` results in this pass.

        Args:
            stats: counts to update (holds, timeouts, held seconds).
            needed: results the pass must have produced (= pace messages published so far).
            final: wait for the results of every set of the pass just played instead.

        Returns:
            True when it had to wait.

        Raises:
            BagError: a strict pace timed out, or nothing has published the result topic for
                PACE_PUBLISHER_GONE_S (the node is gone).
        """
        listener, opts = self._listener, self.options
        needed = self._pass_sets if final else needed
        started = time.monotonic()
        deadline = started + opts.pace_timeout
        gone_since = None
        held = False
        resend_at = started + PACE_RESEND_S
        while True:
            self._check_context()
            with listener.condition:
                have = listener.results - self._results_base
                if have < needed:
                    held = True
                    listener.condition.wait(min(_POLL_S, max(0.0, deadline - time.monotonic())))
                    have = listener.results - self._results_base
            if have >= needed or self._stop.is_set():
                break
            now = time.monotonic()
            if now >= resend_at and self._set_messages:
                for publisher, raw in self._set_messages:
                    publisher.publish(raw)
                stats.pace_resends += 1
                resend_at = now + PACE_RESEND_S
            if self._node.count_publishers(opts.pace_result) == 0:
                gone_since = gone_since or now
                if now - gone_since >= PACE_PUBLISHER_GONE_S:
                    raise BagError(f'nothing publishes {opts.pace_result!r} any more (for '
                                   f'{PACE_PUBLISHER_GONE_S:g} s): the paced node is gone, '
                                   f'after {have} of {needed} result(s)')
            else:
                gone_since = None
            if now >= deadline:
                stats.pace_timeouts += 1
                if opts.pace_strict:
                    raise BagError(f'no result on {opts.pace_result!r} within '
                                   f'{opts.pace_timeout:g} s for set {needed} of the pass '
                                   f'(have {have})')
                # forgive the missing result: the next set waits for its own result only
                with listener.condition:
                    self._results_base = listener.results - needed
                break
        if held:
            stats.pace_holds += 1
            stats.held_s += time.monotonic() - started
        return held

    def _publish_clock(self, stamp_ns: int, stats: PlayStats) -> None:
        """Publish /clock = stamp (kept non-decreasing within a pass, repeats dropped)."""
        if self._clock_pub is None:
            return
        if self._last_clock is not None and stamp_ns <= self._last_clock:
            return
        self._last_clock = stamp_ns
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = ns_to_stamp(stamp_ns)
        self._clock_pub.publish(msg)
        stats.clock += 1

    def _sleep_until(self, deadline: float) -> bool:
        """Sleep until a monotonic deadline in short waits; True if stopped meanwhile."""
        while True:
            self._check_context()
            remaining = deadline - self._monotonic()
            if remaining <= 0:
                return False
            if self._wait(min(remaining, _POLL_S)):
                return True

    def _check_context(self) -> None:
        """Raise ExternalShutdownException once rclpy's context is shut down (signal)."""
        if not self._node.context.ok():
            raise ExternalShutdownException()


def _absolute(topic: str) -> str:
    """Bag topic names are absolute; accept 'chatter' for '/chatter'."""
    return topic if topic.startswith('/') else f'/{topic}'


# -- command line ----------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    """Build the ``play_bag`` argument parser."""
    parser = argparse.ArgumentParser(
        prog='play_bag',
        description='Publish a rosbag2 (MCAP or sqlite3) through rclpy with its recorded '
                    'timing, like `ros2 bag play`. Messages go out as the serialised bytes '
                    'stored in the bag; topics whose message type is not importable here are '
                    'skipped with a warning. Nodes with use_sim_time follow /clock. QoS per '
                    'topic: the recorded offered_qos_profiles (merged to the strongest offer), '
                    'else RELIABLE/VOLATILE (/tf_static: TRANSIENT_LOCAL depth 1). Ctrl-C or '
                    'SIGTERM stops it (exit code 0); a bad bag, topic, remapping or value '
                    'exits with code 2. ROS arguments go after --ros-args.',
        epilog='example: play_bag data/scene-0061 --rate 2 --loop --remap /cam_front/image_rect/'
               'compressed:=/camera/compressed --wait-for-subscribers 1')
    parser.add_argument('bag', type=Path,
                        help='bag directory (with metadata.yaml) or a single .mcap/.db3 file')
    parser.add_argument('-r', '--rate', type=float, default=1.0,
                        help='playback speed factor: a message stamped t is published '
                             '(t - t0) / RATE wall seconds after the start, t0 being the bag '
                             'start plus --start (default: %(default)s)')
    parser.add_argument('-l', '--loop', action='store_true',
                        help='play again from the start offset after the last message, until '
                             'interrupted (/clock jumps back at every repetition)')
    parser.add_argument('-s', '--start', '--start-offset', dest='start', type=float,
                        default=0.0, metavar='SECONDS',
                        help='start this many bag seconds after the first message '
                             '(default: %(default)s)')
    parser.add_argument('--topics', nargs='+', default=[], metavar='TOPIC',
                        help='play only these bag topics (default: every topic with an '
                             'importable type); a name not in the bag is an error. Put BAG '
                             'before this option')
    parser.add_argument('--remap', action='append', default=[], metavar='OLD:=NEW',
                        help='publish bag topic OLD under the name NEW (repeatable)')
    parser.add_argument('--delay', type=float, default=0.0, metavar='SECONDS',
                        help='wall seconds to sleep before the first message, after waiting '
                             'for subscribers (default: %(default)s)')
    parser.add_argument('--clock', type=float, default=DEFAULT_CLOCK_HZ, metavar='HZ',
                        help='periodic /clock ticks per wall second between messages; the '
                             'message time is also published on /clock right before every '
                             'message, and 0 keeps only those. While the player publishes the '
                             "clock, the bag's own /clock topic is not replayed "
                             '(default: %(default)s)')
    parser.add_argument('--no-clock', action='store_true',
                        help='publish no /clock at all (a /clock topic in the bag is then '
                             'replayed like any other)')
    parser.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                        help='before playing, wait until the first played topic (the first '
                             '--topics entry, else the first bag topic by name; after '
                             'remapping) has N matched subscribers. This sees only the '
                             "player's side of the match: add a short --delay if the very "
                             'first messages must arrive (default: %(default)s, no wait)')
    parser.add_argument('--wait-all-topics', action='store_true',
                        help='wait for the --wait-for-subscribers count on every played topic, '
                             'not only the first (a node that needs every camera from the first '
                             'set on)')
    parser.add_argument('--wait-timeout', type=float, default=DEFAULT_WAIT_TIMEOUT,
                        metavar='SECONDS',
                        help='give up (exit code 2) when those subscribers have not appeared '
                             'after this long (default: %(default)s)')
    parser.add_argument('--qos-depth', type=int, default=DEFAULT_QOS_DEPTH, metavar='N',
                        help='history depth of topics the bag recorded no QoS for; recorded '
                             'profiles keep their own depth (default: %(default)s)')
    parser.add_argument('--wait-for-acked', type=float, default=DEFAULT_WAIT_ACKED,
                        metavar='SECONDS',
                        help='at the end, wait up to this long until reliable subscribers have '
                             'acknowledged every message, so that the last ones are not lost '
                             'when the player exits (DDS acknowledges on its heartbeats, which '
                             'can take ~3 s); 0 exits at once (default: %(default)s)')
    pace = parser.add_argument_group(
        'closed-loop pacing', 'evaluate a node on a bag without drops: each message of '
        '--pace-topic after the first waits until the node has published one --pace-result '
        'message per --pace-topic message so far (i.e. finished the previous set), or until '
        '--pace-timeout; a node that keeps up is never held. Off by default (real time, late '
        'sets are dropped by the node and counted)')
    pace.add_argument('--pace-topic', default='', metavar='TOPIC',
                      help='bag topic whose every message starts an input set, e.g. the first '
                           'camera (/cam_front/image_rect/compressed)')
    pace.add_argument('--pace-result', default=DEFAULT_PACE_RESULT, metavar='TOPIC',
                      help='topic with one message per processed set (default: %(default)s)')
    pace.add_argument('--pace-timeout', type=float, default=DEFAULT_PACE_TIMEOUT,
                      metavar='SECONDS', help='longest wait for one result; then the next set '
                      'goes out anyway and the timeout is counted (default: %(default)s)')
    pace.add_argument('--pace-strict', action='store_true',
                      help='a pace timeout is an error (exit code 2) instead of a warning')
    record = parser.add_argument_group('recording', 'write what arrives on some topics while '
                                       'the bag plays into a new bag (e.g. the node outputs, '
                                       'for render_results)')
    record.add_argument('--record', type=Path, metavar='DIR', help='the new bag folder')
    record.add_argument('--record-topics', nargs='+', default=[], metavar='TOPIC',
                        help='topics to record (types from the graph)')
    record.add_argument('--record-grace', type=float, default=DEFAULT_RECORD_GRACE,
                        metavar='SECONDS', help='keep recording this long after the last '
                        'message and result (default: %(default)s)')
    record.add_argument('--overwrite', action='store_true',
                        help='replace an existing --record bag (once the new one is complete)')
    return parser


def options_from_args(args: argparse.Namespace) -> PlayOptions:
    """Build PlayOptions from parsed ``play_bag`` arguments.

    Raises:
        BagError: a --remap value is not OLD:=NEW, or a value is out of range.

    """
    options = PlayOptions(
        rate=args.rate, loop=args.loop, start_offset=args.start, topics=tuple(args.topics),
        remap=dict(parse_remap(spec) for spec in args.remap), delay=args.delay,
        clock=not args.no_clock, clock_hz=args.clock,
        wait_for_subscribers=args.wait_for_subscribers, wait_all_topics=args.wait_all_topics,
        wait_timeout=args.wait_timeout,
        qos_depth=args.qos_depth, wait_acked=args.wait_for_acked, pace_topic=args.pace_topic,
        pace_result=args.pace_result, pace_timeout=args.pace_timeout,
        pace_strict=args.pace_strict, record=args.record, record_topics=tuple(args.record_topics),
        record_grace=args.record_grace, overwrite=args.overwrite)
    options.validate()
    if options.record is not None and options.record.exists() and not options.overwrite:
        raise BagError(f'record bag {str(options.record)!r} exists already; pass --overwrite '
                       'to replace it')
    return options


class _Status:
    """One-line progress on stderr: a tqdm bar on a terminal, one line per pass otherwise."""

    def __init__(self):
        self._tty = sys.stderr.isatty()
        self._bar = None
        self._pass = -1
        self._pass_began = time.monotonic()

    def update(self, event: PlayProgress) -> None:
        """Progress callback for ``BagPlayer.play``."""
        if event.pass_index != self._pass:
            self._end_pass()
            self._pass = event.pass_index
            self._pass_began = time.monotonic()
            if self._tty:
                self._bar = tqdm(total=round(event.duration_s, 2), file=sys.stderr,
                                 desc=f'pass {event.pass_index + 1}', leave=False,
                                 bar_format='{desc}: {percentage:3.0f}%|{bar}| '
                                            '{n:.2f}/{total:.2f} bag s [{elapsed}{postfix}]')
        if self._bar is not None:
            self._bar.n = min(round(event.position_s, 2), self._bar.total)
            self._bar.set_postfix_str(f'{event.published} msgs', refresh=False)
            self._bar.update(0)   # redraws at most every tqdm mininterval

    def close(self, stats: Optional[PlayStats], note: str = '') -> None:
        """Finish the bar and print the summary line (``note`` goes in front of it)."""
        self._end_pass()
        if stats is not None:
            per = ', '.join(f'{name} {n}' for name, n in stats.published.items())
            print(f'play_bag: {note}published {stats.total} messages in {stats.passes} '
                  f'complete pass(es), {stats.clock} /clock, {stats.wall_s:.2f} s wall ({per})',
                  file=sys.stderr, flush=True)
            if stats.paced_results or stats.pace_holds or stats.pace_timeouts:
                print(f'play_bag: paced: {stats.paced_results} result(s), held '
                      f'{stats.pace_holds} time(s) for {stats.held_s:.2f} s, '
                      f'{stats.pace_resends} resend(s), {stats.pace_timeouts} timeout(s)',
                      file=sys.stderr, flush=True)
            if stats.recorded:
                per = ', '.join(f'{name} {n}' for name, n in stats.recorded.items())
                print(f'play_bag: recorded {sum(stats.recorded.values())} messages ({per})',
                      file=sys.stderr, flush=True)

    def _end_pass(self) -> None:
        """Close the bar of the current pass; off a terminal, print one line for it."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self._pass >= 0 and not self._tty:
            print(f'play_bag: pass {self._pass + 1} ended '
                  f'({time.monotonic() - self._pass_began:.2f} s wall)',
                  file=sys.stderr, flush=True)
        self._pass = -1


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Separate ``--ros-args ... [--]`` sections from the player's own arguments.

    Only those sections go to rclpy: rcl also strips (and applies, as deprecated node-wide
    remappings) bare ``OLD:=NEW`` tokens, which here are --remap values.
    """
    own, ros, in_ros = [], [], False
    for token in argv:
        if token == '--ros-args':
            in_ros = True
            ros.append(token)
        elif in_ros and token == '--':
            in_ros = False
        else:
            (ros if in_ros else own).append(token)
    return own, ros


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``play_bag``; returns the exit code (see dvgt2_ros.cli: 2 on bad input)."""
    own, ros = split_ros_args(list(sys.argv[1:] if argv is None else argv))
    args = build_parser().parse_args(own)
    return run_main('play_bag', lambda: _play(args, ros))


def _play(args: argparse.Namespace, ros: list[str]) -> int:
    options = options_from_args(args)
    plan_playback(args.bag, options)   # fail fast, before any DDS participant exists
    rclpy.init(args=[NODE_NAME, *ros])
    node = player = status = None
    try:
        node = Node(NODE_NAME)
        player = BagPlayer(node, args.bag, options)
        log = node.get_logger()
        for topic, msgtype in player.skipped.items():
            log.warning(f'skipping topic {topic!r}: message type {msgtype!r} is not importable '
                        'here')
        for topic in player.plan.excluded:
            log.info(f"not replaying the bag's {topic!r}: the player publishes the clock")
        log.info(f'playing {str(player.plan.bag)!r}: {len(player.plan.topics)} topic(s), '
                 f'{player.plan.duration_s:.2f} bag s at rate {options.rate:g}'
                 + (', looping' if options.loop else ''))
        status = _Status()
        status.close(player.play(progress=status.update))
        return 0
    except (KeyboardInterrupt, ExternalShutdownException, Terminated):
        if status is not None:
            status.close(player.stats, note='interrupted; ')
        return 0
    except BaseException:
        if status is not None:
            status.close(None)
        raise
    finally:
        if player is not None:
            player.destroy()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
