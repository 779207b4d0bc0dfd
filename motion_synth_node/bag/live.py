"""``motion-synth bag play`` and ``bag record``: bags to and from live rclpy topics (no ros2 CLI needed).

Both move serialized messages (CDR bytes) untouched: play publishes each
recorded message raw at its recorded time (scaled by ``rate``), with the QoS
it was recorded with; record subscribes raw and writes what arrives. Play can
publish ``/clock`` (bag time) so nodes with ``use_sim_time`` run on the
recording's clock, as ``ros2 bag play --clock`` does.
"""
from __future__ import annotations

import importlib
import signal
import sys
import threading
import time

from motion_synth_node.bag import storage
from motion_synth_node.errors import MotionSynthError

CLOCK_TOPIC = '/clock'
RECORD_FLUSH_S = 1.0                 # bag record puts what it got on disk this often (kill -9 loses the rest)


def message_class(msgtype: str):
    """Return the rclpy message class of ``pkg/msg/Name``, or None where it is not installed."""
    package, _, name = msgtype.partition('/msg/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError, ValueError):
        return None


def _rclpy_qos(profiles, log=None, topic: str = ''):
    """Return an rclpy QoSProfile from a bag's recorded profiles (reliable, volatile, depth 10 if none).

    Publishers that recorded different reliability or durability are played
    with the default (reliable, volatile: what reaches the most subscribers),
    as ``ros2 bag play`` does, with a warning through ``log``; the depth is
    the largest recorded.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    if not profiles:
        return qos
    policies = {(profile.reliability.name, profile.durability.name) for profile in profiles}
    if len(policies) == 1:
        reliability, durability = next(iter(policies))
        if reliability == 'BEST_EFFORT':
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        if durability == 'TRANSIENT_LOCAL':
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    elif log is not None:
        offered = ', '.join(f'{r.lower()}/{d.lower()}' for r, d in sorted(policies))
        log(f'warning: {topic}: its {len(profiles)} recorded publishers offered different QoS ({offered}): '
            'played reliable/volatile')
    depths = [int(profile.depth) for profile in profiles
              if profile.history.name == 'KEEP_LAST' and profile.depth > 0]
    if depths:
        qos.depth = max(depths)
    return qos


def _bag_qos(profile):
    """Return the rosbags Qos written to a bag for a discovered publisher's rclpy QoSProfile.

    Discovery carries no history (rmw reports it unknown, depth 0): written as such, as rosbag2
    does, not as a keep-last depth the publisher never had; ``bag play`` then uses keep-last 10.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    known = profile.history == HistoryPolicy.KEEP_LAST and profile.depth > 0
    return storage.qos_profile(reliable=profile.reliability != ReliabilityPolicy.BEST_EFFORT,
                               depth=int(profile.depth) if known else None,
                               transient_local=profile.durability == DurabilityPolicy.TRANSIENT_LOCAL)


class _Ros:
    """rclpy initialised without its signal handlers (SIGINT/SIGTERM end the loop as KeyboardInterrupt)."""

    def __init__(self, name: str, use_sim_time: bool = False):
        import rclpy
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions

        self.rclpy = rclpy
        rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
        if threading.current_thread() is threading.main_thread():   # also where a shell ignored SIGINT
            signal.signal(signal.SIGINT, signal.default_int_handler)
            signal.signal(signal.SIGTERM, signal.default_int_handler)
        self.node = rclpy.create_node(name, parameter_overrides=[
            Parameter('use_sim_time', Parameter.Type.BOOL, use_sim_time)])

    def close(self):
        from motion_synth_node.ros_teardown import EXIT_QUIET_WAIT_S, bounded_teardown, wait_for_quiet_graph

        wait_for_quiet_graph(self.node, timeout_s=EXIT_QUIET_WAIT_S)
        with bounded_teardown():                  # Fast DDS can deadlock here for good (ros_teardown)
            self.node.destroy_node()
            self.rclpy.try_shutdown()


def play_bag(path, rate: float = 1.0, loop: bool = False, start_offset_s: float = 0.0, topics=None,
             clock_hz: float | None = None, wait_for_subscribers_s: float = 0.0, min_subscribers: int = 1,
             log=print) -> int:
    """Publish the bag's messages at the recorded rate until done (or SIGINT); return an exit code."""
    if rate <= 0:
        raise MotionSynthError(f'--rate must be > 0, got {rate}')
    with storage.open_bag(path) as bag:
        for line in bag.problems:
            log(f'warning: {line}')
        chosen = list(bag.topics) if not topics else [t if t.startswith('/') else '/' + t for t in topics]
        missing = [t for t in chosen if t not in bag.topics]
        if missing:
            raise MotionSynthError(f'{path}: no topics {missing}; the bag has {sorted(bag.topics)}')
        classes = {}
        for topic in chosen:
            cls = message_class(bag.topics[topic].msgtype)
            if cls is None:
                log(f'warning: {topic}: message type {bag.topics[topic].msgtype} is not installed here: '
                    'not played')
            else:
                classes[topic] = cls
        messages = [(stamp, topic, raw) for topic, _, stamp, raw in bag.messages(topics=list(classes))]
        qos = {topic: _rclpy_qos(bag.topics[topic].qos, log, topic) for topic in classes}
    if not messages:
        raise MotionSynthError(f'{path}: no messages to play')
    first = messages[0][0] + int(start_offset_s * 1e9)
    messages = [m for m in messages if m[0] >= first]
    if not messages:
        raise MotionSynthError(f'{path}: nothing after --start-offset {start_offset_s:g} s')
    ros = _Ros('motion_synth_bag_play')
    played = 0
    try:
        publishers = {topic: ros.node.create_publisher(classes[topic], topic, qos[topic])
                      for topic in classes}
        clock_publisher = None
        if clock_hz:
            from rosgraph_msgs.msg import Clock

            clock_publisher = ros.node.create_publisher(Clock, CLOCK_TOPIC, 10)
        if wait_for_subscribers_s > 0:
            deadline = time.monotonic() + wait_for_subscribers_s
            while time.monotonic() < deadline and any(
                    p.get_subscription_count() < min_subscribers for p in publishers.values()):
                time.sleep(0.02)
            lonely = [t for t, p in publishers.items() if p.get_subscription_count() < min_subscribers]
            if lonely:
                log(f'warning: starting without {min_subscribers} subscriber(s) on {", ".join(lonely)}')
        duration = (messages[-1][0] - first) * 1e-9
        log(f'playing {len(messages)} messages on {len(publishers)} topics, {duration:.1f} s of bag time at '
            f'rate {rate:g}' + (f', /clock at {clock_hz:g} Hz' if clock_hz else '')
            + (', looping' if loop else ''))
        state = {'bag_ns': first, 'wall': time.monotonic(), 'origin': first}
        stop = threading.Event()
        clock_thread = None
        if clock_publisher is not None:
            clock_thread = threading.Thread(target=_publish_clock, daemon=True,
                                            args=(clock_publisher, state, rate, clock_hz, stop))
            clock_thread.start()
        try:
            while True:
                state['wall'], state['origin'] = time.monotonic(), first
                for stamp, topic, raw in messages:
                    delay = state['wall'] + (stamp - first) * 1e-9 / rate - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    publishers[topic].publish(raw)
                    played += 1
                if not loop:
                    break
        finally:
            stop.set()
            if clock_thread is not None:
                clock_thread.join(timeout=1.0)
        log(f'played {played} messages')
    except KeyboardInterrupt:
        log(f'interrupted after {played} messages')
    finally:
        ros.close()
    return 0


def _publish_clock(publisher, state, rate: float, hz: float, stop: threading.Event):
    """Publish bag time (origin + elapsed wall time x rate) on /clock every 1/hz s until ``stop``."""
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    while not stop.is_set():
        nanoseconds = state['origin'] + int((time.monotonic() - state['wall']) * rate * 1e9)
        seconds, nanoseconds = divmod(nanoseconds, 1_000_000_000)
        publisher.publish(Clock(clock=Time(sec=seconds, nanosec=nanoseconds)))
        stop.wait(1.0 / hz)


def _parse_topic(spec: str) -> tuple[str, str | None]:
    """``/topic`` or ``/topic:pkg/msg/Type`` -> (topic, type or None)."""
    topic, _, msgtype = spec.partition(':')
    topic = topic if topic.startswith('/') else '/' + topic
    return topic, msgtype or None


def record_bag(out, topics, storage_name: str = 'mcap', duration_s: float | None = None,
               discovery_timeout_s: float = 10.0, use_sim_time: bool = False, overwrite: bool = False,
               log=print) -> int:
    """Write the chosen topics to a new bag until SIGINT or ``duration_s``; return an exit code.

    ``topics``: ``/name`` (type discovered on the graph) or ``/name:pkg/msg/Type``.
    QoS follows the publishers (best effort if any publisher is).
    """
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    wanted = dict(_parse_topic(spec) for spec in topics)
    ros = _Ros('motion_synth_bag_record', use_sim_time=use_sim_time)
    writer = None
    counts, before_clock = {}, {}
    try:
        deadline = time.monotonic() + discovery_timeout_s
        while any(t is None for t in wanted.values()) and time.monotonic() < deadline:
            graph = dict(ros.node.get_topic_names_and_types())
            for topic, msgtype in wanted.items():
                if msgtype is None and graph.get(topic):
                    wanted[topic] = graph[topic][0]
            time.sleep(0.05)
        unknown = [t for t, m in wanted.items() if m is None]
        if unknown:
            log(f'warning: no publisher of {", ".join(unknown)} within {discovery_timeout_s:g} s: '
                'not recorded '
                '(give the type as TOPIC:pkg/msg/Type to record it anyway)')
        chosen = {t: m for t, m in wanted.items() if m is not None and message_class(m) is not None
                  and m in storage.typestore().fielddefs}
        for topic in set(wanted) - set(chosen) - set(unknown):
            log(f'warning: {topic}: type {wanted[topic]} not installed or unknown to rosbags: not recorded')
        if not chosen:
            raise MotionSynthError('none of the topics can be recorded')
        writer = storage.create_writer(out, storage_name, overwrite=overwrite)
        writer.open()
        for topic, msgtype in sorted(chosen.items()):
            infos = ros.node.get_publishers_info_by_topic(topic)
            best_effort = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
            qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT if best_effort
                             else ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
            offered = [_bag_qos(info.qos_profile) for info in infos]    # none known yet: [] as rosbag2
            connection = storage.add_topic(writer, topic, msgtype, offered)
            counts[topic] = 0
            ros.node.create_subscription(message_class(msgtype), topic,
                                         _writer_callback(writer, connection, ros.node, counts, topic,
                                                          before_clock), qos,
                                         raw=True)
        log(f'recording {len(chosen)} topics to {out}: {", ".join(sorted(chosen))}')
        sys.stdout.flush()
        executor = SingleThreadedExecutor()
        executor.add_node(ros.node)
        end = time.monotonic() + duration_s if duration_s else None
        flushed = time.monotonic()
        while end is None or time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() - flushed >= RECORD_FLUSH_S:    # a kill -9 loses at most this much
                storage.flush_writer(writer)
                flushed = time.monotonic()
    except KeyboardInterrupt:
        pass
    finally:
        if writer is not None:
            writer.close()
            log(f'wrote {out}: ' + ', '.join(f'{t} {n}' for t, n in sorted(counts.items())))
            if before_clock:
                log('not recorded, received before the first /clock (use_sim_time): '
                    + ', '.join(f'{t} {n}' for t, n in sorted(before_clock.items())))
        ros.close()
    return 0


def _writer_callback(writer, connection, node, counts, topic, before_clock):
    def write(raw: bytes):
        stamp = node.get_clock().now().nanoseconds
        if stamp == 0:                        # use_sim_time before the first /clock: no time to log it at
            before_clock[topic] = before_clock.get(topic, 0) + 1
            return
        writer.write(connection, stamp, raw)
        counts[topic] += 1
    return write
