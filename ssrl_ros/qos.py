"""QoS profiles shared by the nodes."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""State a late joiner must get: the active task, the task sequence, the latest observation."""

STREAM = QoSProfile(depth=10_000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
"""Per-step data that recorders must not lose (transitions, actions). The depth, on the publisher
and on the subscriber, covers a reader that falls seconds behind (a starved recorder process):
KEEP_LAST overwrites the oldest sample once the history is full, before it is taken."""

SENSOR = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
"""Monitoring streams (joint states, rewards, episode events)."""

LATCHED_QUEUE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Subscriber side of a latched stream that must not drop messages (observations in lockstep):
the last message on joining, and a queue so that no observation is overwritten by another."""
