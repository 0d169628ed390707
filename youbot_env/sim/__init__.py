"""The batched simulation engine: N lanes of the task stepped by one kernel (imports ``core`` only).

``engine`` holds the state arrays and the reset logic, ``_kernels`` the fused step, ``perturb``
the wheel-slip / lag / noise models, ``rewards`` the reward terms.
"""
