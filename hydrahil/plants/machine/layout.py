"""Where each number lives in the flat arrays the compiled machine physics reads.

The machine's parameters travel to the kernel as one float array: a header, the pump,
the excavator linkage (zeros when the machine has none), then one block per function.
Its state is one array too: the three pump states, then five states per function.
"""
from __future__ import annotations

# header
N_FUNCTIONS, BETA, DP_LAM, GRAVITY, LS_THRESHOLD = range(5)
HEADER = 5

# pump block, from PUMP
(PUMP_KIND, PUMP_DISPLACEMENT, PUMP_SPEED, PUMP_MARGIN, PUMP_CUTOFF, PUMP_SWASH_LAG, PUMP_GAIN,
 PUMP_INTEGRAL_TIME, PUMP_LEAKAGE, PUMP_VOLUME, PUMP_RELIEF, PUMP_RELIEF_GAIN, PUMP_UNLOAD_GAIN) = range(13)
PUMP = HEADER
PUMP_SIZE = 13
#: Pump kinds.
LOAD_SENSING, FIXED = 0.0, 1.0

# linkage block, from LINKAGE: three joints of JOINT_SIZE, then the swing's
(PIN_A, PIN_B, ANGLE_OFFSET, ANGLE_SIGN, LENGTH_MIN, LINK_LENGTH, LINK_MASS, LINK_COM) = range(8)
JOINT_SIZE = 8
JOINTS = 3
FOOT_RADIUS, SWING_INERTIA, PAYLOAD = JOINTS * JOINT_SIZE, JOINTS * JOINT_SIZE + 1, JOINTS * JOINT_SIZE + 2
LINKAGE = PUMP + PUMP_SIZE
LINKAGE_SIZE = JOINTS * JOINT_SIZE + 3

# function block, from FUNCTIONS + i * FUNCTION_SIZE
(KIND, AREA_A, AREA_B, STROKE, VOLUME_A, VOLUME_B, MASS, DAMPING, FORCE, LEAKAGE, FLOW_A, FLOW_B, DP_RATED,
 OUT_A, OUT_B, POST, SPOOL_LAG, PORT_RELIEF, PORT_RELIEF_GAIN, MAKEUP_GAIN, JOINT) = range(21)
FUNCTION_SIZE = 21
FUNCTIONS = LINKAGE + LINKAGE_SIZE
#: Function kinds.
CYLINDER, MOTOR = 0.0, 1.0
#: Joint roles (the JOINT entry): no linkage, boom, arm, bucket, swing.
NO_JOINT, BOOM, ARM, BUCKET, SWING = -1.0, 0.0, 1.0, 2.0, 3.0

# state array
PUMP_PRESSURE, PUMP_EPS, PUMP_INTEGRAL = range(3)
PUMP_STATES = 3
POSITION, RATE, PRESSURE_A, PRESSURE_B, SPOOL = range(5)
FUNCTION_STATES = 5

# flow array (what the right-hand side also reports): the pump's, then per function
PUMP_FLOW, RELIEF_FLOW, UNLOAD_FLOW, LS_PRESSURE, SATURATED = range(5)
PUMP_FLOWS = 5
(SUPPLY_FLOW, PORT_A_FLOW, PORT_B_FLOW, RELIEF_A, RELIEF_B, MAKEUP_A, MAKEUP_B, LEAK_FLOW, LINKAGE_FORCE,
 MOVED_MASS) = range(10)
FUNCTION_FLOWS = 10
