"""A trained model on a recording, step by step as the robot would run it: ``stream``
builds each step's inputs with the sample stage and batches them through the model,
``alarms`` and ``baseline`` turn scores into alarms (the paper's real-time test and its
LiDAR baseline), ``report`` and ``figure`` write scores.csv, report.json and timelines."""
