"""PAAD on the robot, ROS 1 (rospy): subscribe to the four topics, score each 10 Hz step
with the exported ONNX model, publish the score and the alarm.

    python examples/ros1_node.py paad.onnx [--threshold 0.5] [--select receive]

Everything but the ROS callbacks is ``paad_data.deploy.onboard.OnboardDetector``: each
message's serialised bytes (``rospy.AnyMsg``, so the node never deserialises a message
itself) go to its ``push``, which builds the step's inputs with paad-data's own
streaming sample builder, exactly as ``replay`` and extraction build them, and runs the
model in onnxruntime. No torch is imported. Replaying a bag with ``rosbag play --clock``
and ``use_sim_time`` true gives replay's scores.

Publishes: ``/paad/score`` (std_msgs/Float32, per scored step), ``/paad/alarm``
(std_msgs/Bool, per step: true where an alarm is raised), ``/paad/probabilities``
(std_msgs/Float32MultiArray, the T probabilities).
"""

from __future__ import annotations

import threading
from typing import Any

from paad_data.deploy.onboard import OnboardDetector, StepResult, start_node


def main(argv: list[str] | None = None) -> None:
    # The model first, then ROS: one line each, not a traceback.
    core: OnboardDetector
    core, _ = start_node(argv, name="ros1_node", description=__doc__.splitlines()[0],
                         ros_module="rospy", ros="ROS 1", encoding="ros1")

    import rospy
    from std_msgs.msg import Bool, Float32, Float32MultiArray

    rospy.init_node("paad_detector")
    score = rospy.Publisher("/paad/score", Float32, queue_size=10)
    alarm = rospy.Publisher("/paad/alarm", Bool, queue_size=10)
    probabilities = rospy.Publisher("/paad/probabilities", Float32MultiArray, queue_size=10)
    lock = threading.Lock()  # rospy runs each subscription's callbacks on its own thread

    def publish(step: StepResult) -> None:
        if step.probabilities is not None:
            score.publish(Float32(data=step.score))
            probabilities.publish(Float32MultiArray(data=[float(p) for p in step.probabilities]))
        alarm.publish(Bool(data=step.alarm))
        if step.alarm:
            rospy.logwarn("PAAD alarm: score %.3f", step.score)
        for dis in step.disengagements_ns:
            rospy.loginfo("disengagement at %d ns", dis)

    def on_message(msg: Any, topic: str) -> None:
        with lock:
            for step in core.push(topic, rospy.Time.now().to_nsec(), msg._buff):
                publish(step)

    for topic in core.subscriptions:
        rospy.Subscriber(topic, rospy.AnyMsg, on_message, callback_args=topic,
                         queue_size=50, buff_size=1 << 22)
    rospy.spin()


if __name__ == "__main__":
    main()
