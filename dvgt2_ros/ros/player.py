# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Play a rosbag2 (MCAP or sqlite3) through rclpy: a ``ros2 bag play`` for pip-only Jazzy.

The bag is read with ``rosbags.highlevel.AnyReader`` and every message is published as the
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
import math
from pathlib import Path
import sys
import threading
import time
from typing import Callable, Mapping, Optional, Sequence

from dvgt2_ros.bag.errors import BagError
from dvgt2_ros.bag.topics import TF_STATIC
from dvgt2_ros.bag.typestore import typestore
from dvgt2_ros.cli import run_main, Terminated
from dvgt2_ros.geometry import NS_PER_S, ns_to_stamp
import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import InvalidTopicNameException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.validate_topic_name import validate_topic_name
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import ConnectionExtRosbag2, QosDurability, QosHistory, QosReliability
from rosgraph_msgs.msg import Clock
from tqdm import tqdm

CLOCK_TOPIC = '/clock'
DEFAULT_CLOCK_HZ = 40.0
DEFAULT_QOS_DEPTH = 10
DEFAULT_WAIT_TIMEOUT = 30.0
DEFAULT_WAIT_ACKED = 5.0      # the command line's default; the library does not wait
NODE_NAME = 'play_bag'

# Longest single sleep: how quickly a shut-down context (SIGINT/SIGTERM) is noticed.
_POLL_S = 0.1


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
        wait_timeout: seconds to wait for those subscribers before giving up (BagError).
        qos_depth: history depth for topics the bag recorded no QoS for.
        wait_acked: after the last message, wait up to this many seconds until reliable
            subscribers acknowledged everything (like ``ros2 bag play --wait-for-all-acked``;
            acknowledgements come with DDS heartbeats, so this can take seconds); 0: no wait.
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
    wait_timeout: float = DEFAULT_WAIT_TIMEOUT
    qos_depth: int = DEFAULT_QOS_DEPTH
    wait_acked: float = 0.0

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
        )
        for name, value, ok, expected in checks:
            if not ok:
                raise BagError(f'{name} must be {expected}, got {value!r}')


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
    """

    published: dict[str, int] = field(default_factory=dict)
    clock: int = 0
    passes: int = 0
    wall_s: float = 0.0
    stopped: bool = False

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
    try:
        with AnyReader([path], default_typestore=typestore()) as reader:
            infos = reader.topics
            if not infos:
                raise BagError(f'bag {str(path)!r} contains no topics')
            start_ns, end_ns = reader.start_time, reader.end_time
    except AnyReaderError as err:
        raise BagError(f'cannot read bag {str(path)!r}: {err}') from None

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

    t0 = start_ns + round(options.start_offset * NS_PER_S)
    if t0 >= end_ns:
        raise BagError(f'start offset {options.start_offset!r} s is beyond the end of the bag '
                       f'({(end_ns - start_ns) / NS_PER_S:.3f} s long)')
    return PlaybackPlan(path, tuple(plans), skipped, tuple(excluded), t0, end_ns, options)


class BagPlayer:
    """Publishes a rosbag2 through an rclpy node, honouring the bag timestamps.

    The constructor validates bag and options and creates the publishers (so discovery starts
    at once); ``play()`` blocks until the bag is played (or forever with ``loop``) and returns
    a ``PlayStats``. ``stop()`` may be called from another thread. The node does not need to be
    spun. Nothing is logged: see ``skipped`` / ``plan.excluded`` for topics left out.
    """

    def __init__(self, node: Node, bag: Path | str, options: Optional[PlayOptions] = None):
        """Plan the playback of ``bag`` and create one publisher per played output topic.

        Raises:
            BagError: as ``plan_playback``.

        """
        self._node = node
        self.plan = plan_playback(bag, options)
        self.options = self.plan.options
        self._stop = threading.Event()
        self._publishers = {}
        for topic in self.plan.topics:
            if topic.output not in self._publishers:
                self._publishers[topic.output] = node.create_publisher(
                    topic.msg_class, topic.output, topic.qos)
        self._clock_pub = None
        if self.options.clock:
            self._clock_pub = node.create_publisher(
                Clock, CLOCK_TOPIC,
                QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE))
        self._last_clock: Optional[int] = None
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
            BagError: the subscribers did not appear within ``wait_timeout``, or the bag
                could not be read.
            ExternalShutdownException: the rclpy context was shut down (SIGINT/SIGTERM).

        """
        self._stop.clear()
        opts = self.options
        stats = self.stats = PlayStats(published=dict.fromkeys(self.outputs, 0))
        if opts.wait_for_subscribers > 0:
            first = self.outputs[0]
            if not self.wait_for_subscribers(opts.wait_for_subscribers, opts.wait_timeout):
                if self._stop.is_set():
                    stats.stopped = True
                    return stats
                raise BagError(
                    f'timed out after {opts.wait_timeout:g} s waiting for '
                    f'{opts.wait_for_subscribers} subscriber(s) on {first!r} '
                    f'(have {self.subscription_count(first)})')
        if opts.delay > 0 and self._sleep_until(time.monotonic() + opts.delay):
            stats.stopped = True
            return stats

        by_topic = {t.topic: self._publishers[t.output] for t in self.plan.topics}
        output_of = {t.topic: t.output for t in self.plan.topics}
        began = time.monotonic()
        try:
            with AnyReader([self.plan.bag], default_typestore=typestore()) as reader:
                connections = [c for c in reader.connections if c.topic in by_topic]
                pass_index = 0
                while True:
                    played = self._play_pass(reader, connections, by_topic, output_of,
                                             pass_index, stats, progress)
                    if self._stop.is_set():
                        stats.stopped = True
                        break
                    stats.passes += 1
                    pass_index += 1
                    if not opts.loop or played == 0:
                        break
        except AnyReaderError as err:
            raise BagError(f'cannot read bag {str(self.plan.bag)!r}: {err}') from None
        finally:
            stats.wall_s = time.monotonic() - began
        if opts.wait_acked > 0:
            self.wait_for_acked(opts.wait_acked)
        return stats

    def destroy(self) -> None:
        """Destroy the publishers (the node stays; call before ``node.destroy_node()``)."""
        for pub in self._publishers.values():
            self._node.destroy_publisher(pub)
        self._publishers = {}
        if self._clock_pub is not None:
            self._node.destroy_publisher(self._clock_pub)
            self._clock_pub = None

    # -- internals ---------------------------------------------------------------------------

    def _play_pass(self, reader, connections, by_topic, output_of, pass_index, stats, progress):
        """Publish one pass from t0 to the last message; returns the messages published."""
        t0, rate = self.plan.start_ns, self.options.rate
        period = 1.0 / self.options.clock_hz if self._clock_pub and self.options.clock_hz else 0
        origin = time.monotonic()
        self._last_clock = None
        self._publish_clock(t0, stats)   # /clock jumps to the start of the pass
        next_tick = origin + period
        played = 0
        for conn, stamp, raw in reader.messages(connections=connections, start=t0):
            due = origin + (stamp - t0) / rate / NS_PER_S
            while True:
                now = time.monotonic()
                if period and now >= next_tick and now < due:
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
            by_topic[conn.topic].publish(bytes(raw))
            stats.published[output_of[conn.topic]] += 1
            played += 1
            if progress is not None:
                progress(PlayProgress(pass_index, (stamp - t0) / NS_PER_S, self.plan.duration_s,
                                      stats.total))
            if self._stop.is_set():
                return played
        return played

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
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            if self._stop.wait(min(remaining, _POLL_S)):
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
        wait_for_subscribers=args.wait_for_subscribers, wait_timeout=args.wait_timeout,
        qos_depth=args.qos_depth, wait_acked=args.wait_for_acked)
    options.validate()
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
