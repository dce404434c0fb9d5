"""The Python reference envs (gymnasium-robotics 1.4.2 on mujoco 3.17.0), importable by the other
scripts: `import reference_env` registers every env with the workaround below applied.

Enum workaround: with gymnasium-robotics 1.4.2 + mujoco 3.17.0 + numpy 2.x,
mujoco_utils.set_joint_qpos (and get_joint_qpos / set_joint_qvel / get_joint_qvel) asserts
    joint_type in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
where joint_type is an np.int32 from model.jnt_type. The tuple membership test calls the pybind
enum's __eq__ with the np.int32, which is False, so gym.make("FetchPush-v4") dies in _env_setup.
We do NOT run with -O. Instead mujoco_utils' global `mujoco` is replaced by a shim module whose
mjtJoint holds plain ints (the values of the real enum, checked below); every other attribute is
forwarded to the real mujoco module. Only that membership test changes outcome: the ndim chosen
for each joint type is the same as with the real enum, so the simulation is unaffected.
"""

import types

import gymnasium as gym
import gymnasium_robotics
import mujoco
from gymnasium_robotics.utils import mujoco_utils

_JOINT_TYPES = dict(mjJNT_FREE=0, mjJNT_BALL=1, mjJNT_SLIDE=2, mjJNT_HINGE=3)
for _name, _value in _JOINT_TYPES.items():
    assert int(getattr(mujoco.mjtJoint, _name)) == _value, _name


class _MujocoShim(types.ModuleType):
    def __getattr__(self, name):
        return getattr(mujoco, name)


_shim = _MujocoShim("mujoco_enum_shim")
_shim.mjtJoint = types.SimpleNamespace(**_JOINT_TYPES)
mujoco_utils.mujoco = _shim
gym.register_envs(gymnasium_robotics)
