"""Motion: the SMPL skeleton, rotation math, forward kinematics and motion file formats."""
