"""QoS profiles of the topic contract, each chosen for what its topic carries.

- LOCKSTEP (state, action, skill, reset): RELIABLE so that no tick is lost on a healthy link (a lost
  action would cost an action timeout, a lost state a stalled lockstep); KEEP_LAST with depth 16 so a slow
  subscriber never blocks the publisher (KEEP_ALL + RELIABLE would back-pressure the simulation). In
  lockstep at most two states are in flight (a terminal state and the next reset state), so 16 never
  overflows; in free-running mode a subscriber that falls more than 16 ticks behind loses the oldest ones,
  which shows as a gap in ``tick``. VOLATILE: a late joiner must not act on old ticks.
- LATCHED (policy_weights/*, env_spec, step_permit, step_request): RELIABLE + TRANSIENT_LOCAL + KEEP_LAST 1:
  the latest value is state, not an event; a node that starts late receives it at once (ROS 1 "latched").
- METRICS: RELIABLE, KEEP_LAST 100, VOLATILE: monitoring data, a small burst buffer, no replay.
- CLOCK: BEST_EFFORT, KEEP_LAST 1, VOLATILE, as rclcpp::ClockQoS and rclpy's TimeSource subscription; only
  the newest time matters and the lockstep protocol never relies on /clock (ticks travel in the messages).
- OBSERVER: a *subscriber-side* profile for readers outside the lockstep that must see every tick (the
  bring-up's episode monitor): LOCKSTEP's reliability and durability (so it matches every publisher of
  the contract) with a reader queue of OBSERVER_DEPTH. The DDS threads file samples into it as they
  arrive, so a reader whose Python callbacks fall seconds behind the simulation loses nothing; with depth
  16 it lost states whenever it lagged 16 ticks.
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LOCKSTEP_DEPTH = 16

LOCKSTEP = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=LOCKSTEP_DEPTH, durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
METRICS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=100,
                     durability=DurabilityPolicy.VOLATILE)
OBSERVER_DEPTH = 10_000  # ~10 s of a lockstep simulation at 1000 ticks/s; < 1 MB of maze states
OBSERVER = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=OBSERVER_DEPTH, durability=DurabilityPolicy.VOLATILE)
CLOCK = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=1,
                   durability=DurabilityPolicy.VOLATILE)

# topic kind -> profile (the same names as msgs_py.topics)
STATE = ACTION = SKILL = RESET = LOCKSTEP
POLICY_WEIGHTS = ENV_SPEC = STEP_PERMIT = STEP_REQUEST = LATCHED
