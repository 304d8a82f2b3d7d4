"""A trained policy out of the simulator: ONNX, one C99 file with Action2RPM
(:mod:`quad_mj.deploy.export`), and an out-of-tree controller app for the Crazyflie firmware with
its software-in-the-loop harness (:mod:`quad_mj.deploy.crazyflie`, :mod:`quad_mj.deploy.crazyflie_sil`)."""
