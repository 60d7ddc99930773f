"""Synthetic multi-view scenes and the simulated single-view encoder's error model (no rclpy).

    rig.py          random rigs (2-8 m, varied height / tilt, close-ups) of geometry.cameras.Camera
    poses.py        random poses inside joint limits, shapes, expressions, smooth motion
    scene.py        world <-> camera-frame parameters, BodyGroundTruth, motion sequences
    occlusion.py    geometric self-occlusion of joints (capsule body model, ray tests)
    observation.py  what a camera sees: projections, occlusion, apparent sizes, facing
    noise.py        the noise model: causes (blur, hidden difficulty), error levels, structured failures
    shared.py       the pose-dependent bias every view of a moment shares
    tokens.py       the encoder's cues (only what an image shows), tokens and per-joint confidence
    views.py        one camera's ViewEstimate (params, camera estimate, tokens, confidence, boxes)
    dataset.py      independent multi-view samples for training and evaluation
    render.py       shaded mesh images for synthetic bags
    encoder.py      the simulated encoder backend (ground truth in, noisy ViewEstimate out)
    landmark_views.py  what the landmarks encoder would publish for a simulated view
    sim_bag.py      `muc-ros sim`: synthetic multi-view bags
"""
