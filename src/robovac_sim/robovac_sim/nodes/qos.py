"""The QoS profiles the simulator's nodes share, so publisher and subscriber match."""
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

# Per-tick topics the lockstep protocol depends on: never dropped.
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
# /sim/lockstep_ack: one message per participant per tick.
ACK = QoSProfile(depth=50)
# /robovac/state (interfaces.md: reliable, transient local).
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /sim/events: rare and must not be missed by a late joiner, so latched with history.
EVENTS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
