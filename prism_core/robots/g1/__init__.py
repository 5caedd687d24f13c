"""The Unitree G1 29-DoF: constants, MjSpec model, velocity policy, scripted-arm control."""
