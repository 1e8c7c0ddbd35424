from __future__ import annotations

import numpy as np
import pytest

from cathlog.errors import RecordingError
from cathlog.record import schema as s
from tests.record.conftest import correction, fuzzy, perception, step_record, summary


@pytest.mark.parametrize(
    "record",
    [step_record(1, 3), perception(0, 2), correction(2), fuzzy(0, 1), summary(1)],
    ids=lambda r: type(r).__name__,
)
def test_record_survives_protobuf_bytes(record):
    cls = type(record)
    data = record.to_proto().SerializeToString()
    back = cls.from_proto(s.PROTO[cls.PROTO_NAME].FromString(data))
    assert back == record


def test_every_topic_has_one_type_and_cathlog_types_carry_the_version():
    assert len(s.TOPICS) == len(set(s.TOPICS)) == 9
    for topic, cls in s.TOPIC_TYPES.items():
        name = cls.DESCRIPTOR.full_name
        assert name.startswith(("foxglove.", f"{s.PROTO_PACKAGE}.")), (topic, name)
    for cls in s.RECORD_TYPES.values():
        assert s.TOPIC_TYPES[cls.TOPIC].DESCRIPTOR.full_name == f"cathlog.v1.{cls.PROTO_NAME}"


def test_unknown_source_is_refused_with_the_choices():
    with pytest.raises(RecordingError, match=r"'human'.*policy"):
        s.Step(0, 0, 0.0, (), (), source="human")


@pytest.mark.parametrize("shape", [(6, 8), (6, 8, 3)])
def test_image_message_round_trips(shape):
    image = np.arange(np.prod(shape), dtype=np.uint8).reshape(shape)
    msg = s.image_message(image, 5)
    assert msg.encoding == ("mono8" if len(shape) == 2 else "rgb8")
    assert msg.timestamp.ToNanoseconds() == 5
    np.testing.assert_array_equal(s.image_from_message(msg), image)


@pytest.mark.parametrize("shape", [(720, 960), (6, 8, 3), (1, 1), (0, 4)])
def test_image_bytes_are_the_serialised_image_message(shape):
    image = np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)
    for t in (0, 5, 10**15 + 7):
        assert s.image_bytes(image, t) == s.image_message(image, t).SerializeToString()


def test_image_message_refuses_float_frames():
    with pytest.raises(RecordingError, match=r"float64.*uint8"):
        s.image_message(np.zeros((4, 4)), 0)


def test_tip_heading_is_a_rotation_about_the_image_z():
    msg = s.tip_message((10.0, 20.0), 90.0, 0)  # pointing up in the image
    q = msg.pose.orientation
    assert (msg.pose.position.x, msg.pose.position.y) == (10.0, 20.0)
    # -90 deg about z (z into the image, y down) turns +x into -y: up on screen
    assert q.z == pytest.approx(-np.sqrt(0.5)) and q.w == pytest.approx(np.sqrt(0.5))
