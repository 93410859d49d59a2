"""``replay --mcap``: the annotated MCAP read back with the mcap reader and its decoders:
its topics, schemas, message counts and times match scores.csv and the recording."""

from __future__ import annotations

import base64
import csv
import json
from collections import Counter, defaultdict

import cv2
import numpy as np
import pytest
from deploy_data import needs_deploy
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap_ros1.decoder import DecoderFactory as Ros1DecoderFactory

from paad_data.recording import open_recording
from paad_data.replay.report import ReplaySettings
from paad_data.replay.run import replay
from paad_data.synth import TOPICS

INPUTS = {"/terrasentia/usb_cam_node/rotated/compressed": "sensor_msgs/CompressedImage",
          "/terrasentia/scan": "sensor_msgs/LaserScan",
          "/terrasentia/mpc_node/mpc_pred_vals": "geometry_msgs/PoseArray",
          "/terrasentia/nav_mode": "fpn_msgs/Terrabot"}
ANNOTATIONS = {"/paad/score": "paad.Score", "/paad/probabilities": "paad.Probabilities",
               "/paad/alarm": "paad.Alarm", "/paad/disengagement": "paad.Disengagement",
               "/paad/events": "foxglove.Log", "/paad/camera_path": "foxglove.CompressedImage",
               "/paad/scan": "foxglove.LaserScan"}


class JsonDecoders(DecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


@pytest.fixture(scope="module")
def annotated(field, tiny_model, tmp_path_factory):
    needs_deploy()
    out = tmp_path_factory.mktemp("mcap")
    result = replay([field.test_recording], out / "replay",
                    ReplaySettings(threshold=tiny_model.threshold, baseline="lidar"),
                    model=tiny_model.onnx, mcap=out / "day.mcap")
    assert result.mcaps == [out / "day.mcap"]
    with (out / "replay" / "scores.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    messages = defaultdict(list)
    with (out / "day.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[Ros1DecoderFactory(), JsonDecoders()])
        summary = reader.get_summary()
        order = []
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=False):
            messages[channel.topic].append((message, decoded, schema))
            order.append(message.log_time)
    return result, rows, summary, messages, order


def test_topics_and_schemas(annotated) -> None:
    _, _, summary, _, _ = annotated
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == set(INPUTS) | set(ANNOTATIONS)
    assert set(INPUTS) == set(TOPICS.values())
    for topic, name in INPUTS.items():  # copied as they were: ROS1 with its definition
        schema = summary.schemas[channels[topic].schema_id]
        assert (schema.name, schema.encoding, channels[topic].message_encoding) == \
            (name, "ros1msg", "ros1")
        assert b"MSG: std_msgs/Header" in schema.data or topic.endswith("nav_mode")
    for topic, name in ANNOTATIONS.items():  # JSON with Foxglove's (or paad's) schemas
        schema = summary.schemas[channels[topic].schema_id]
        assert (schema.name, schema.encoding, channels[topic].message_encoding) == \
            (name, "jsonschema", "json")
        text = json.loads(schema.data)
        assert text["title"] == name and text["type"] == "object"
    camera = json.loads(summary.schemas[channels["/paad/camera_path"].schema_id].data)
    assert set(camera["properties"]) == {"timestamp", "frame_id", "data", "format"}
    assert camera["properties"]["data"]["contentEncoding"] == "base64"
    scan = json.loads(summary.schemas[channels["/paad/scan"].schema_id].data)
    assert set(scan["properties"]) == {"timestamp", "frame_id", "pose", "start_angle",
                                       "end_angle", "ranges", "intensities"}


def test_counts_and_times_match_scores_csv(annotated) -> None:
    result, rows, _, messages, order = annotated
    assert order == sorted(order)  # written in time order
    times = [int(r["time_ns"]) for r in rows]
    score = messages["/paad/score"]
    assert [m.log_time for m, _, _ in score] == times
    assert [d["status"] for _, d, _ in score] == [r["status"] for r in rows]
    assert [d["alarm"] for _, d, _ in score] == [r["paad_alarm"] == "1" for r in rows]
    for (_, d, _), r in zip(score, rows, strict=True):
        assert (d["score"] is None) == (r["paad_score"] == "")
        if d["score"] is not None:
            assert d["score"] == pytest.approx(float(r["paad_score"]), abs=1e-9)
        assert d["lidar_alarm"] == (r["lidar_alarm"] == "1")
    scored = [r for r in rows if r["p0"] != ""]
    probs = messages["/paad/probabilities"]
    assert [m.log_time for m, _, _ in probs] == [int(r["time_ns"]) for r in scored]
    for (_, d, _), r in zip(probs, scored, strict=True):
        assert d["probabilities"] == pytest.approx([float(r[f"p{k}"]) for k in range(10)],
                                                   abs=1e-7)
    assert [m.log_time for m, _, _ in messages["/paad/camera_path"]] == \
        [int(r["time_ns"]) for r in scored]
    alarms = [(int(r["time_ns"]), det) for r in rows for det in ("paad", "lidar")
              if r[f"{det}_alarm"] == "1"]
    got = [(m.log_time, d["detector"]) for m, d, _ in messages["/paad/alarm"]]
    assert sorted(got) == sorted(alarms) and len(alarms) >= 2
    dis = sorted(int(v) for r in rows for v in r["disengagement_ns"].split(";") if v)
    assert [m.log_time for m, _, _ in messages["/paad/disengagement"]] == dis and dis
    report = result.report["recordings"][0]
    assert dis == report["disengagements_ns"]
    detected = [d["detected"]["paad"] for _, d, _ in messages["/paad/disengagement"]]
    assert sum(detected) == report["detectors"]["paad"]["detected"]
    assert len(messages["/paad/events"]) == len(alarms) + len(dis)
    levels = Counter(d["level"] for _, d, _ in messages["/paad/events"])
    assert levels == {3: len(alarms), 4: len(dis)}


def test_the_inputs_are_the_recordings_messages(field, annotated) -> None:
    _, _, _, messages, _ = annotated
    with open_recording(field.test_recording) as rec:
        for topic in INPUTS:
            raws = list(rec.raw_messages([topic]))
            got = messages[topic]
            assert [m.log_time for m, _, _ in got] == [r.log_time_ns for r in raws]
            assert all(m.data == bytes(r.data) for (m, _, _), r in zip(got, raws, strict=True))
    scans = messages["/terrasentia/scan"]
    foxglove = messages["/paad/scan"]
    assert [m.log_time for m, _, _ in foxglove] == [m.log_time for m, _, _ in scans]
    for (_, ros, _), (_, fox, _) in list(zip(scans, foxglove, strict=True))[::50]:
        assert len(fox["ranges"]) == len(ros.ranges) == 1081
        assert fox["start_angle"] == pytest.approx(ros.angle_min)
        finite = np.isfinite(np.asarray(ros.ranges))
        assert np.allclose(np.asarray(fox["ranges"])[finite], np.asarray(ros.ranges)[finite],
                           atol=1e-4)
        assert fox["timestamp"]["sec"] == ros.header.stamp.secs


def test_the_camera_with_its_path(annotated) -> None:
    _, _, _, messages, _ = annotated
    frames = messages["/paad/camera_path"]
    for _, d, _ in frames[:: max(len(frames) // 5, 1)]:
        assert d["format"] == "jpeg" and d["frame_id"] == "camera"
        image = cv2.imdecode(np.frombuffer(base64.b64decode(d["data"]), np.uint8),
                             cv2.IMREAD_COLOR)
        assert image.shape == (240, 320, 3)


def test_several_recordings_write_a_folder(field, tiny_model, tmp_path) -> None:
    needs_deploy()
    from paad_data.errors import UsageError

    (tmp_path / "file.mcap").write_bytes(b"")
    with pytest.raises(UsageError, match="give a folder"):
        replay(field.recordings, tmp_path / "r", ReplaySettings(), model=tiny_model.onnx,
               mcap=tmp_path / "file.mcap")
