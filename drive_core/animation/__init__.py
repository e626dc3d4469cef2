"""Motion: skeletal animation clips, forward kinematics, retargeting and secondary motion."""
