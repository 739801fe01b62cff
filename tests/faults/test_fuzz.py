"""Bad input everywhere: random frames, payloads, values, fault texts and scenarios never crash."""
import math

import can
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hydrahil.drives import VALVE_CYLINDER
from hydrahil.errors import ConfigError
from hydrahil.faults import parse_fault
from hydrahil.faults.scenario import faults_from_document
from hydrahil.matrix.codec import NonFiniteSignal
from hydrahil.matrix.e2e_profiles import COUNTER_MODULO
from hydrahil.nodes.factory import build_controller_node, build_plant_node, load_matrix

CODEC = load_matrix(VALVE_CYLINDER)
IDS = sorted(frame_id for frame_id, _ in CODEC.by_id)
FUZZ = settings(max_examples=300, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def frames(draw):
    """Any frame a bus can carry, and frames of the matrix's IDs with right lengths and CRCs."""
    kind = draw(st.sampled_from(["random", "matrix", "protected", "remote", "error", "fd"]))
    if kind in ("matrix", "protected"):
        codec = CODEC.by_id[draw(st.sampled_from(IDS)), False]
        data = bytearray(draw(st.binary(min_size=codec.length, max_size=codec.length)))
        if kind == "protected":  # passes the CRC: the decoder and the handlers see random content
            codec.protect(data, draw(st.integers(0, COUNTER_MODULO[codec.profile] - 1)))
        return can.Message(arbitration_id=codec.frame_id, is_extended_id=False, data=bytes(data))
    if kind == "fd":
        return can.Message(arbitration_id=draw(st.sampled_from(IDS)), is_fd=True, is_extended_id=False,
                           data=draw(st.binary(max_size=64)))
    extended = draw(st.booleans())
    can_id = draw(st.integers(0, (1 << 29) - 1 if extended else 0x7FF))
    if kind == "remote":
        return can.Message(arbitration_id=can_id, is_extended_id=extended, is_remote_frame=True,
                           dlc=draw(st.integers(0, 8)))
    if kind == "error":
        return can.Message(arbitration_id=can_id, is_error_frame=True)
    return can.Message(arbitration_id=can_id, is_extended_id=extended, data=draw(st.binary(max_size=8)))


def _started(node):
    sent = []
    node.start(0.0, sent.append)
    return node, sent


@FUZZ
@given(st.lists(frames(), min_size=1, max_size=30))
def test_inbox_accepts_or_counts_every_frame(batch):
    inbox = build_plant_node(record=False).inbox
    for msg in batch:
        accepted = inbox.accept(msg.arbitration_id, msg.is_extended_id, msg.data)
        if accepted is not None:
            _, values = accepted
            assert all(math.isfinite(v) for v in values.values())


@FUZZ
@given(st.lists(frames(), min_size=1, max_size=30))
def test_plant_node_survives_any_frame_and_ticks_on(batch):
    plant, _sent = _started(build_plant_node(record=False))
    for k, msg in enumerate(batch, start=1):
        plant.on_frame(msg, k * 1e-3 - 5e-4)
        plant.on_tick(k * 1e-3)
    assert plant.state.name in ("INIT", "RUNNING", "FAIL_SAFE")  # random commands never fault the model
    assert math.isfinite(plant.plant.xv_cmd) and abs(plant.plant.sensors()["SpoolPosition"]) <= 100.0


@FUZZ
@given(st.lists(frames(), min_size=1, max_size=30), st.sampled_from(["event", "cycle"]))
def test_controller_node_survives_any_frame_and_ticks_on(batch, trigger):
    controller, sent = _started(build_controller_node(reference="step:0.05", trigger=trigger, record=False))
    for k, msg in enumerate(batch, start=1):
        controller.on_frame(msg, k * 1e-3 - 5e-4)
        controller.on_tick(k * 1e-3)
    command = CODEC.by_name["ValveCommandFrame"]
    for msg in sent:
        if msg.arbitration_id == command.frame_id:
            assert -100.0 <= command.decode(msg.data)["ValveCommand"] <= 100.0


values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6).map(float))


@FUZZ
@given(st.sampled_from(sorted(CODEC.by_name)), st.data())
def test_codec_saturates_or_refuses_any_value_and_round_trips(name, data):
    codec = CODEC.by_name[name]
    physical = {signal: data.draw(values, label=signal) for signal in codec.signal_names}
    try:
        payload = codec.encode(physical)
    except NonFiniteSignal:
        assert not all(math.isfinite(v) for v in physical.values())
        return
    assert len(payload) == codec.length and codec.receiver().check(payload).value == "initial"
    decoded = codec.decode(payload)
    for signal, value in physical.items():
        cantools_signal = codec.message.get_signal_by_name(signal)
        clipped = min(max(value, cantools_signal.minimum), cantools_signal.maximum)
        assert abs(decoded[signal] - clipped) <= abs(cantools_signal.scale) / 2 + 1e-9 * max(1.0, abs(clipped))


@FUZZ
@given(st.text(alphabet=st.characters(codec="utf-8"), max_size=60)
       | st.builds(lambda k, s, d, o: f"{k}:{s}:{d}:{o}", st.sampled_from(["drop", "noise", "flood", "delay", "x"]),
                   st.text(max_size=6), st.text(max_size=6), st.text(max_size=20)))
def test_any_fault_text_parses_or_is_one_config_error(text):
    try:
        parse_fault(text)
    except ConfigError as exc:
        assert "\n" not in str(exc)


json_like = st.recursive(st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=8),
                         lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                                     max_size=4), max_leaves=12)
entries = st.fixed_dictionaries(
    {"kind": st.sampled_from(["drop", "noise", "leakage", "flood", "wrong-dlc", "delay", "offset", 3]),
     "start_s": st.one_of(st.floats(), st.integers(), st.text(max_size=4))},
    optional={name: json_like for name in ("duration_s", "rate", "signal", "sigma", "Cl", "load", "id", "dlc", "ms",
                                           "value", "sender", "seed", "bogus")})


@FUZZ
@given(st.one_of(json_like, st.fixed_dictionaries({"fault": st.lists(entries | json_like, max_size=4)})))
def test_any_scenario_document_loads_or_is_one_config_error(document):
    try:
        faults = faults_from_document(document, "fuzz.toml")
    except ConfigError as exc:
        assert "\n" not in str(exc)
    else:
        assert all(f.start_s >= 0 and f.duration_s > 0 for f in faults)
