"""The onboard node's core (``OnboardDetector``) driven with a recording's messages gives
replay's steps: times, statuses, probabilities, scores, alarms and disengagements, under
both selection rules; the ROS examples, run against stand-ins of rospy and rclpy that play
the recording, publish replay's scores; and they import no torch."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from deploy_data import needs_deploy

from paad_data.recording import open_recording
from paad_data.replay.report import ReplaySettings
from paad_data.replay.run import replay
from paad_data.replay.stream import STATUSES

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def replays(field, tiny_model, tmp_path_factory):
    needs_deploy()
    out = tmp_path_factory.mktemp("node")
    return {select: replay([field.test_recording], out / select,
                           ReplaySettings(threshold=tiny_model.threshold, select=select),
                           model=tiny_model.onnx).results[0]
            for select in ("receive", "stamp")}


def _drive(field, tiny_model, select):
    from paad_data.deploy.onboard import OnboardDetector

    with open_recording(field.test_recording) as rec:
        node = OnboardDetector(tiny_model.onnx, threshold=tiny_model.threshold, select=select,
                               start_ns=rec.info.start_ns)
        steps = []
        for raw in rec.raw_messages(list(node.subscriptions)):
            steps += node.push(raw.topic, raw.log_time_ns, bytes(raw.data))
    return steps


@pytest.mark.parametrize("select", ["receive", "stamp"])
def test_the_node_core_gives_replays_steps(field, tiny_model, replays, select) -> None:
    steps = _drive(field, tiny_model, select)
    result = replays[select]
    t = result.trace
    n = len(steps)
    # Every step but the last few, which wait for a message after them (the recording ends).
    assert n >= len(t.tick_ns) - (12 if select == "stamp" else 2) and n > 200
    assert [s.tick_ns for s in steps] == t.tick_ns[:n].tolist()
    assert [s.status for s in steps] == [STATUSES[i] for i in t.status[:n]]
    assert [s.mode for s in steps] == [{-1: "unknown", 0: "manual", 1: "autonomous"}[int(m)]
                                       for m in t.mode[:n]]
    scored = t.scored[:n]
    probs = np.array([s.probabilities for s in steps if s.probabilities is not None])
    assert probs.shape == (int(scored.sum()), 10)
    assert float(np.max(np.abs(probs - t.probabilities[:n][scored]))) < 1e-6
    model = result.detections["paad"]
    assert np.allclose([s.score for s in steps], model.scores[:n], atol=1e-6, equal_nan=True)
    assert [s.alarm for s in steps] == model.alarms[:n].tolist()
    assert sum(s.alarm for s in steps) >= 2
    seen = {i: s.disengagements_ns for i, s in enumerate(steps) if s.disengagements_ns}
    want: dict[int, tuple[int, ...]] = {}
    for row, dis in zip(t.disengagement_row.tolist(), t.disengagements_ns.tolist(),
                        strict=True):
        want[row] = (*want.get(row, ()), dis)
    assert seen == want and want


def _recorded(recording, topics):
    with open_recording(recording) as rec:
        return rec.info.start_ns, [(raw.topic, raw.log_time_ns, bytes(raw.data))
                                   for raw in rec.raw_messages(topics)]


class _Msg:
    def __init__(self, data=None, **_):
        self.data = data


def _std_msgs():
    std = types.ModuleType("std_msgs")
    msg = types.ModuleType("std_msgs.msg")
    for name in ("Bool", "Float32", "Float32MultiArray"):
        setattr(msg, name, type(name, (_Msg,), {}))
    std.msg = msg
    return {"std_msgs": std, "std_msgs.msg": msg}


class _Publisher:
    def __init__(self, topic, log):
        self.topic, self.log = topic, log

    def publish(self, msg):
        self.log.append((self.topic, msg.data))


def _load(name):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _published_scores(log):
    return [v for topic, v in log if topic == "/paad/score"]


def test_the_ros1_example_publishes_replays_scores(field, tiny_model, replays,
                                                   monkeypatch) -> None:
    """rospy stand-in: AnyMsg subscriptions get ``_buff``, the clock is the recording's."""
    from paad_data.config import ExtractConfig

    t = ExtractConfig().topics
    topics = [t.camera.topic, t.lidar.topic, t.plan.topic, t.mode.topic]
    _, messages = _recorded(field.test_recording, topics)
    log, subs, clock = [], {}, [0]
    rospy = types.ModuleType("rospy")
    rospy.AnyMsg = object
    rospy.init_node = lambda name: None
    rospy.Publisher = lambda topic, kind, queue_size: _Publisher(topic, log)
    rospy.Subscriber = lambda topic, kind, callback, callback_args, **_: subs.setdefault(
        topic, (callback, callback_args))
    rospy.Time = types.SimpleNamespace(now=lambda: types.SimpleNamespace(
        to_nsec=lambda: clock[0]))
    rospy.logwarn = rospy.loginfo = lambda *a: None

    def spin():
        for topic, receive_ns, data in messages:
            clock[0] = receive_ns
            callback, arg = subs[topic]
            callback(types.SimpleNamespace(_buff=data), arg)

    rospy.spin = spin
    for name, module in {"rospy": rospy, **_std_msgs()}.items():
        monkeypatch.setitem(sys.modules, name, module)
    _load("ros1_node").main([str(tiny_model.onnx), "--threshold", str(tiny_model.threshold)])
    assert set(subs) == set(topics)
    # Its clock starts at its first message, replay's at the recording's first: the same
    # here (the synthetic recordings hold the four topics only).
    want = replays["receive"].detections["paad"].scores
    want = want[np.isfinite(want)]
    got = _published_scores(log)
    assert len(got) >= len(want) - 2
    assert np.allclose(got, want[: len(got)], atol=1e-6)
    alarms = [v for topic, v in log if topic == "/paad/alarm"]
    assert sum(alarms) == int(replays["receive"].detections["paad"].alarms[: len(alarms)].sum())


def test_the_ros2_example_publishes_replays_scores(field, tiny_model, monkeypatch,
                                                   tmp_path) -> None:
    """rclpy stand-in: raw subscriptions get the CDR bytes of a ROS 2 recording of the
    test day (the same simulated day, written as a ROS 2 bag), the clock is its own."""
    from deploy_data import KNOBS

    from paad_data.synth import MSGTYPES, TOPICS, write_recording

    kinds = {TOPICS[role]: MSGTYPES[role] for role in TOPICS}
    day = write_recording(tmp_path / "day1-ros2", fmt="ros2", seed=5, minutes=field.minutes,
                          day_index=1, knobs=KNOBS)
    want = replay([day], tmp_path / "replay", ReplaySettings(
        threshold=tiny_model.threshold, select="receive"), model=tiny_model.onnx).results[0]
    _, messages = _recorded(day, list(kinds))
    log, subs, clock = [], {}, [0]

    class Node:
        def __init__(self, name):
            self.name = name

        def create_subscription(self, kind, topic, callback, qos, raw=False):
            assert raw and kind.__name__ == kinds[topic].split("/")[-1]
            subs[topic] = callback

        def create_publisher(self, kind, topic, depth):
            return _Publisher(topic, log)

        def get_clock(self):
            return types.SimpleNamespace(now=lambda: types.SimpleNamespace(
                nanoseconds=clock[0]))

        def get_logger(self):
            return types.SimpleNamespace(warning=lambda *a: None, info=lambda *a: None)

        def destroy_node(self):
            pass

    def spin(node):
        for topic, receive_ns, data in messages:
            clock[0] = receive_ns
            subs[topic](data)

    rclpy = types.ModuleType("rclpy")
    rclpy.init = lambda args=None: None
    rclpy.shutdown = lambda: None
    rclpy.spin = spin
    node_mod = types.ModuleType("rclpy.node")
    node_mod.Node = Node
    qos = types.ModuleType("rclpy.qos")
    qos.qos_profile_sensor_data = object()
    fakes = {"rclpy": rclpy, "rclpy.node": node_mod, "rclpy.qos": qos, **_std_msgs()}
    for msgtype in kinds.values():
        pkg, _, name = msgtype.split("/")
        module = fakes.setdefault(f"{pkg}.msg", types.ModuleType(f"{pkg}.msg"))
        setattr(module, name, type(name, (), {}))
    for name, module in fakes.items():
        monkeypatch.setitem(sys.modules, name, module)
    _load("ros2_node").main([str(tiny_model.onnx), "--threshold", str(tiny_model.threshold)])
    assert want.trace.scored.sum() > 100 and len(want.trace.disengagements_ns) >= 1
    scores = want.detections["paad"].scores
    scores = scores[np.isfinite(scores)]
    got = _published_scores(log)
    assert len(got) >= len(scores) - 2
    assert np.allclose(got, scores[: len(got)], atol=1e-6)
    alarms = [v for topic, v in log if topic == "/paad/alarm"]
    assert sum(alarms) == int(want.detections["paad"].alarms[: len(alarms)].sum())


@pytest.mark.parametrize("name", ["ros1_node", "ros2_node"])
def test_the_examples_import_no_torch(field, tiny_model, name) -> None:
    needs_deploy()
    code = f"""
import importlib.util, sys
spec = importlib.util.spec_from_file_location("ex", {str(EXAMPLES / (name + '.py'))!r})
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
from paad_data.recording import open_recording
from pathlib import Path
core = module.OnboardDetector(Path({str(tiny_model.onnx)!r}))
with open_recording(Path({str(field.test_recording)!r})) as rec:
    steps = []
    for raw in rec.raw_messages(list(core.subscriptions)):
        steps += core.push(raw.topic, raw.log_time_ns, bytes(raw.data))
assert any(s.scored for s in steps)
print("torch" in sys.modules)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=False, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"


@pytest.mark.parametrize("name", ["ros1_node", "ros2_node"])
def test_the_examples_refuse_a_model_or_a_ros_they_cannot_use_in_one_line(
        tiny_model, name, tmp_path, monkeypatch, capsys) -> None:
    """No model file, a file onnxruntime cannot load (beside a good sidecar), and no ROS
    client library: one line naming what is wrong and an exit code, before ROS starts."""
    needs_deploy()
    import shutil

    started = []
    ros = types.ModuleType("rospy" if name == "ros1_node" else "rclpy")
    ros.init_node = ros.init = lambda *a, **k: started.append(a)
    garbage = tmp_path / "paad.onnx"
    garbage.write_bytes(b"\x08\x07not a model at all")
    sidecar = tiny_model.onnx.with_name(tiny_model.onnx.name + ".json")
    shutil.copy(sidecar, tmp_path / "paad.onnx.json")
    node = _load(name)
    for model, with_ros, code, said in (
            (tmp_path / "gone.onnx", True, 12, "gone.onnx"),
            (garbage, True, 12, "not an ONNX model onnxruntime can load"),
            (tiny_model.onnx, False, 13, "is not importable")):
        monkeypatch.setitem(sys.modules, ros.__name__, ros if with_ros else None)
        capsys.readouterr()
        with pytest.raises(SystemExit) as stopped:
            node.main([str(model)])
        err = capsys.readouterr().err
        assert stopped.value.code == code, err
        assert err.count("\n") == 1 and err.startswith(f"{name}: error: ") and said in err
    assert not started
