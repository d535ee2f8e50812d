"""Is each needed input arriving? What the node knows about a topic, and what to tell the user.

Built without ROS: the node gathers the facts of each input stream from the ROS graph (the
resolved topic, its publishers and their QoS, topics of the same type elsewhere) and from its
own counters; :func:`stream_problem` turns them into one sentence naming the topic, its
publishers, a QoS mismatch, and the parameter or remapping that likely fixes it.
"""
from __future__ import annotations

from dataclasses import dataclass

RELIABLE, BEST_EFFORT = 'reliable', 'best_effort'


@dataclass(frozen=True)
class Publisher:
    """One publisher on a topic: its node's fully qualified name and QoS reliability."""

    node: str
    reliability: str


@dataclass(frozen=True)
class StreamFacts:
    """``what``: how the user calls the stream ('odometry',
    'joint states', 'scans'); ``topic``: the resolved (remapped) name; ``remap_from``: the
    node's own topic name (``-r remap_from:=…``); ``launch_argument``: the launch file's
    argument for it ('' when it has none); ``subscription_reliability``: RELIABLE or BEST_EFFORT;
    ``received``: messages so far; ``silent_s``: wall time since the last message (or since the
    start); ``same_type_topics``: other topics of this message type; ``alternative``: a
    parameter change that would read another kind of topic, with the topics it would read
    (e.g. odometry.source joint_states)."""

    what: str
    topic: str
    type_name: str
    remap_from: str
    launch_argument: str
    subscription_reliability: str
    publishers: tuple[Publisher, ...]
    received: int
    silent_s: float
    same_type_topics: tuple[str, ...] = ()
    alternative: str = ''


def incompatible_publishers(facts: StreamFacts) -> tuple[Publisher, ...]:
    """The publishers a subscription of this reliability never receives from (a reliable
    subscription does not match a best-effort publisher; the other way round matches)."""
    if facts.subscription_reliability != RELIABLE:
        return ()
    return tuple(p for p in facts.publishers if p.reliability == BEST_EFFORT)


def _publishers(facts: StreamFacts) -> str:
    n = len(facts.publishers)
    if n == 0:
        return 'no publisher'
    names = ', '.join(sorted({p.node for p in facts.publishers}))
    return f'{n} publisher{"s" if n > 1 else ""} ({names})'


def describe_stream(facts: StreamFacts) -> str:
    """A short status of the stream for the diagnostics (always given)."""
    kinds = sorted({p.reliability for p in facts.publishers})
    qos = f', {"/".join(kinds)}' if kinds else ''
    return (f'{facts.topic}: {_publishers(facts)}{qos}; subscribed '
            f'{facts.subscription_reliability}; {facts.received} received, last '
            f'{facts.silent_s:.1f} s ago' if facts.received else
            f'{facts.topic}: {_publishers(facts)}{qos}; subscribed '
            f'{facts.subscription_reliability}; nothing received yet')


def stream_problem(facts: StreamFacts, *, timeout_s: float) -> str:
    """Why the stream is missing and what to set ('' while messages arrive within
    ``timeout_s`` of wall time)."""
    if facts.silent_s < timeout_s:
        return ''
    since = (f'nothing for {facts.silent_s:.0f} s (after {facts.received} messages)'
             if facts.received else f'nothing in {facts.silent_s:.0f} s')
    head = f'no {facts.what} on {facts.topic} ({facts.type_name}): {since}'
    bad = incompatible_publishers(facts)
    if bad:
        return (f'{head}; {len(bad)} of its {len(facts.publishers)} publishers '
                f'({", ".join(sorted({p.node for p in bad}))}) offer best-effort QoS and the '
                'subscription is reliable, so nothing from them is received: set '
                'odometry.reliability best_effort (or auto)')
    if facts.publishers:
        return (f'{head}, though it has {_publishers(facts)}: check that it is publishing '
                '(a driver stopped, a bag paused?)')
    fixes = []
    others = [t for t in facts.same_type_topics if t != facts.topic]
    launch = f' (launch: {facts.launch_argument}:=…)' if facts.launch_argument else ''
    for topic in others[:3]:
        fixes.append(f'-r {facts.remap_from}:={topic}' + launch.replace('…', topic))
    text = f'{head}; it has no publisher'
    if fixes:
        text += f'. {facts.type_name} is published on {", ".join(others[:3])}: remap with ' + \
            ' or '.join(fixes)
    else:
        text += (f' and no topic has type {facts.type_name}: start its driver, or remap with '
                 f'-r {facts.remap_from}:=/your/topic{launch}')
    if facts.alternative:
        text += f'; or {facts.alternative}'
    return text
