"""A trained policy out of the simulator: ONNX, and one C99 file with Action2RPM
(:mod:`quad_mj.deploy.export`)."""
