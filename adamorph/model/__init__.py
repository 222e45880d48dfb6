"""The unified AdaMorph model: ``network`` (the paper's transformer), ``losses``, ``data``
(windows of a labelled dataset), ``train`` (the loop), ``checkpoint`` (safetensors files) and
``infer`` (a clip -> one ``RobotTrajectory`` per robot). No teacher, no MuJoCo, no numba here."""
