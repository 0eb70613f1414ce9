"""Figures (matplotlib): the objective's landscape (``landscape``) and a plan over its cloud (``plan_figure``).

The trial's own pictures are ``sim.render``'s (MuJoCo's renderer); the robot frame's is ``robot.figure``.
"""
