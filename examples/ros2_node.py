"""PAAD on the robot, ROS 2 (rclpy): subscribe to the four topics, score each 10 Hz step
with the exported ONNX model, publish the score and the alarm.

    python examples/ros2_node.py paad.onnx [--threshold 0.5] [--select receive]

Everything but the ROS callbacks is ``paad_data.deploy.onboard.OnboardDetector``: each
message's serialised bytes go to its ``push`` (subscriptions with ``raw=True``, so the
node never deserialises a message itself), which builds the step's inputs with
paad-data's own streaming sample builder, exactly as ``replay`` and extraction build them,
and runs the model in onnxruntime. No torch is imported. Replaying a bag with
``ros2 bag play --clock`` and ``use_sim_time:=true`` gives replay's scores.

Publishes: ``/paad/score`` (std_msgs/Float32, per scored step), ``/paad/alarm``
(std_msgs/Bool, per step: true where an alarm is raised), ``/paad/probabilities``
(std_msgs/Float32MultiArray, the T probabilities). ``fpn_msgs/msg/Terrabot`` must be
built in the workspace (its definition: paad_data/schemas/msg/fpn_msgs/msg/Terrabot.msg).
"""

from __future__ import annotations

import importlib
from functools import partial
from typing import Any

from paad_data.deploy.onboard import OnboardDetector, StepResult, start_node


def message_class(msgtype: str) -> Any:
    """``sensor_msgs/msg/LaserScan`` -> the rclpy message class."""
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def main(argv: list[str] | None = None) -> None:
    # The model first, then ROS: one line each, not a traceback.
    core: OnboardDetector
    core, ros_args = start_node(argv, name="ros2_node", description=__doc__.splitlines()[0],
                                ros_module="rclpy", ros="ROS 2", encoding="cdr")

    import rclpy
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data
    from std_msgs.msg import Bool, Float32, Float32MultiArray

    class PaadNode(Node):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__("paad_detector")
            self.core = core
            for topic, msgtype in self.core.subscriptions.items():
                self.create_subscription(message_class(msgtype), topic,
                                         partial(self.on_message, topic),
                                         qos_profile_sensor_data, raw=True)
            self.score = self.create_publisher(Float32, "/paad/score", 10)
            self.alarm = self.create_publisher(Bool, "/paad/alarm", 10)
            self.probabilities = self.create_publisher(Float32MultiArray,
                                                       "/paad/probabilities", 10)

        def on_message(self, topic: str, data: bytes) -> None:
            now_ns = self.get_clock().now().nanoseconds
            for step in self.core.push(topic, now_ns, data):
                self.publish(step)

        def publish(self, step: StepResult) -> None:
            if step.probabilities is not None:
                self.score.publish(Float32(data=step.score))
                self.probabilities.publish(
                    Float32MultiArray(data=[float(p) for p in step.probabilities]))
            self.alarm.publish(Bool(data=step.alarm))
            if step.alarm:
                self.get_logger().warning(f"PAAD alarm: score {step.score:.3f}")
            for dis in step.disengagements_ns:
                self.get_logger().info(f"disengagement at {dis} ns")

    rclpy.init(args=ros_args)
    node = PaadNode()
    try:
        rclpy.spin(node)
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    main()
