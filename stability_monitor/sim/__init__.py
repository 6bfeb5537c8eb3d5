"""MuJoCo simulation of a URDF humanoid (the ``sim`` extra): ground truth and the demo."""
