"""Smoother 4: a batch factor-graph smoother on GTSAM (docs/graph.md).

``keyframes`` (keyframe times, IMU sub-steps), ``preintegration`` (CombinedImuFactor
inputs), ``factors`` (GPS / camera / baro / AHRS factors and robust kernels),
``initial`` (the dead-reckoned starting path), ``solve`` (one batch window: graph,
optimiser, marginals), ``smoother`` (sliding windows over a flight -> ``GraphResult``).
"""
