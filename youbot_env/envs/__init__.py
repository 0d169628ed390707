"""Gymnasium on top of the engine: the envs, the vector env, wrappers, the SB3 adapter, the renderer."""
