"""Core math and data of the capstone: numpy + numba, no Gymnasium.

Constants (``params``), SE(3) (``se3``), youBot kinematics (``kinematics``), the reference
trajectory (``trajectory``), FF+PI control with joint limits (``control``), the kinematic cube
model (``cube``), tasks and cases (``task``, ``cases``), the Scene 6/8 CSV formats (``csv_io``),
input validation (``validate``). The numba lane functions every formula is written in are
``_kernels``; the public modules validate and call them.
"""
