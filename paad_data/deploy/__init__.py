"""From a trained checkpoint to the robot: the ONNX (and TorchScript) export of a model
that takes the raw arrays as the shards hold them and normalises them inside its graph,
with a JSON sidecar (inputs, the extraction config, the horizon, the version); the
onnxruntime predictor that replay and the onboard node run; the onboard node's core (the
sample stage's streaming builder fed by live messages, scores and alarms per step); and
the annotated MCAP of a replay, in Foxglove's well-known schemas.

Only ``export`` imports torch; the rest needs numpy, onnxruntime and mcap (the
``[deploy]`` extra), so a robot runs the model without torch installed.
"""
