"""Reading recordings: which decoder path is fastest and correct, per format.

Writes a synthetic recording with the four TerraSentia topics (camera 30 Hz, ~23 KiB
frames; LiDAR 40 Hz, 1081 beams; plan 10 Hz, 19 poses; drive mode 10 Hz) as a ROS1 bag, a
ros2-profile MCAP and a ros1-profile MCAP, then times a full decode of every message:

- ros2 MCAP: rosbags AnyReader; paad-data (mcap records + rosbags deserialize_cdr);
  mcap-ros2-support's decoder (arrays as Python lists);
- ros1 MCAP: paad-data (mcap records + rosbags deserialize_ros1); mcap-ros1-support;
- ROS1 bag: rosbags AnyReader; paad-data.

Usage: python benchmarks/read_bench.py [--seconds 60] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros1.decoder import DecoderFactory as Ros1DecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer as Writer1
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from paad_data.recording import open_recording
from paad_data.resources import packaged_msg_definitions

TERRABOT = "fpn_msgs/msg/Terrabot"
RATES = {"/camera": 30, "/scan": 40, "/plan": 10, "/mode": 10}
TYPES = {"/camera": "sensor_msgs/msg/CompressedImage", "/scan": "sensor_msgs/msg/LaserScan",
         "/plan": "geometry_msgs/msg/PoseArray", "/mode": TERRABOT}


def _store(ros1: bool) -> Any:
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(packaged_msg_definitions()[TERRABOT], TERRABOT))
    return store


def _messages(store: Any, ros1: bool, seconds: int) -> list[tuple[str, int, Any]]:
    t = store.types
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, 23_000, dtype=np.uint8)
    out = []
    for topic, rate in RATES.items():
        for i in range(seconds * rate):
            ns = 1_650_000_000_000_000_000 + i * 1_000_000_000 // rate
            stamp = t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
            hdr = t["std_msgs/msg/Header"](**({"seq": i} if ros1 else {}), stamp=stamp,
                                          frame_id="f")
            if topic == "/camera":
                msg = t[TYPES[topic]](header=hdr, format="jpeg", data=frame)
            elif topic == "/scan":
                msg = t[TYPES[topic]](
                    header=hdr, angle_min=-2.35, angle_max=2.35, angle_increment=0.00436,
                    time_increment=0.0, scan_time=0.025, range_min=0.05, range_max=30.0,
                    ranges=rng.random(1081, dtype=np.float32),
                    intensities=np.zeros(0, np.float32))
            elif topic == "/plan":
                pose = t["geometry_msgs/msg/Pose"](
                    position=t["geometry_msgs/msg/Point"](x=1.0, y=0.0, z=0.0),
                    orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
                msg = t[TYPES[topic]](header=hdr, poses=[pose] * 19)
            else:
                msg = t[TERRABOT](header=hdr, datalog_switch=1, drive_mode=2,
                                  robot_controller_selection=0)
            out.append((topic, ns, msg))
    out.sort(key=lambda m: m[1])
    return out


def write_mcap(path: Path, seconds: int, ros1: bool) -> Path:
    store = _store(ros1)
    with path.open("wb") as dst:
        writer = McapWriter(dst, compression=CompressionType.ZSTD)
        writer.start(profile="ros1" if ros1 else "ros2", library="read_bench")
        chans = {}
        for topic, msgtype in TYPES.items():
            text, _ = store.generate_msgdef(msgtype, ros_version=1 if ros1 else 2)
            schema = writer.register_schema(
                name=msgtype.replace("/msg/", "/") if ros1 else msgtype,
                encoding="ros1msg" if ros1 else "ros2msg", data=text.encode())
            chans[topic] = writer.register_channel(topic, "ros1" if ros1 else "cdr", schema)
        for topic, ns, msg in _messages(store, ros1, seconds):
            raw = store.serialize_ros1(msg, TYPES[topic]) if ros1 else \
                store.serialize_cdr(msg, TYPES[topic])
            writer.add_message(chans[topic], log_time=ns, data=bytes(raw), publish_time=ns)
        writer.finish()
    return path


def write_bag(path: Path, seconds: int) -> Path:
    store = _store(True)
    with Writer1(path) as writer:
        conns = {t: writer.add_connection(t, m, typestore=store) for t, m in TYPES.items()}
        for topic, ns, msg in _messages(store, True, seconds):
            writer.write(conns[topic], ns, store.serialize_ros1(msg, TYPES[topic]))
    return path


def anyreader(path: Path) -> int:
    n = 0
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            n += 1
    return n


def paad(path: Path) -> int:
    with open_recording(path) as rec:
        return sum(1 for _ in rec.messages(list(rec.info.topics)))


def mcap_support(factory: Any) -> Callable[[Path], int]:
    def run(path: Path) -> int:
        with path.open("rb") as src:
            reader = make_reader(src, decoder_factories=[factory()])
            return sum(1 for _ in reader.iter_decoded_messages())
    return run


def scan_only(path: Path) -> int:
    with path.open("rb") as src:
        return sum(1 for _ in make_reader(src).iter_messages())


def timed(fn: Callable[[Path], int], path: Path, repeats: int) -> tuple[float, int]:
    times, n = [], 0
    for _ in range(repeats):
        start = time.perf_counter()
        n = fn(path)
        times.append(time.perf_counter() - start)
    return statistics.median(times), n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        files = {
            "mcap-ros2": write_mcap(folder / "r2.mcap", args.seconds, ros1=False),
            "mcap-ros1": write_mcap(folder / "r1.mcap", args.seconds, ros1=True),
            "ros1 bag": write_bag(folder / "r.bag", args.seconds),
        }
        cases = [
            ("mcap-ros2", "scan only (mcap iter_messages, no decode)", scan_only),
            ("mcap-ros2", "rosbags AnyReader + deserialize_cdr", anyreader),
            ("mcap-ros2", "paad-data (mcap records + deserialize_cdr)", paad),
            ("mcap-ros2", "mcap-ros2-support decoder", mcap_support(Ros2DecoderFactory)),
            ("mcap-ros1", "paad-data (mcap records + deserialize_ros1)", paad),
            ("mcap-ros1", "mcap-ros1-support decoder", mcap_support(Ros1DecoderFactory)),
            ("ros1 bag", "rosbags AnyReader + deserialize_ros1", anyreader),
            ("ros1 bag", "paad-data", paad),
        ]
        print(f"{args.seconds} s recording, median of {args.repeats}")
        for fmt, name, fn in cases:
            seconds, n = timed(fn, files[fmt], args.repeats)
            print(f"{fmt:10} {name:46} {seconds:7.3f} s  {n / seconds:9.0f} msg/s  ({n} msgs)")


if __name__ == "__main__":
    main()
