"""Plants whose slip comes from physics, not from a given signal.

The kinematic plant of the paper (:mod:`slipbench.closedloop.plant`) multiplies each wheel's
rim speed by ``1 - i`` for a slip ``i`` the config prescribes.  The plants here *make* the slip:

- ``traction`` (:mod:`slipbench.closedloop.plants.traction`): the kinematic plant with a
  traction limit, a wheel's ground force bounded by ``mu N`` (it spins when the command asks for
  more, and the robot skids sideways when a turn asks for more than ``mu g``);
- ``mujoco`` (:mod:`slipbench.closedloop.plants.mujoco`): a rigid-body robot on a floor with
  contact friction, in MuJoCo (the optional extra ``slipbench[physics]``).

Both are described by :class:`~slipbench.closedloop.plants.body.Physics` (the robot's body and
its terrain) in :attr:`Scenario.physics <slipbench.closedloop.scenario.Scenario.physics>`; the
slip they make is *measured* as the paper defines it (the contact point's longitudinal ground
speed over the rim speed, over a sample) and is what the traces' ``slip`` holds.
"""
