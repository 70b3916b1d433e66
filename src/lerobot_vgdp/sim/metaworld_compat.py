"""Meta-World on this project's MuJoCo: the import, and the one fix metaworld 3.0.0 needs on MuJoCo 4, in one place.

Why a fix and not another release: metaworld 3.1.x pins ``mujoco==3.3.0`` and this project pins MuJoCo 4 (its
scripted experts are checked on 4.0/4.1, ``benchmarks/expert_success.py``), so pip cannot install both; metaworld
3.0.0, LeRobot's own pin for its ``metaworld`` extra, accepts any ``mujoco>=3.0.0``. On MuJoCo 4 its
``SawyerMocapBase.reset_mocap_welds`` fails while every env is built ("could not broadcast input array from shape
(11,) into shape (12,)"): MuJoCo 4 widened a weld's ``eq_data`` from 11 to 12 numbers, and 3.0.0 assigns its 11
values to the whole row. metaworld 3.1.x changed exactly that line to write the row's first 11 entries
(``eq_data[i, :11]``, the only code difference in ``sawyer_xyz_env.py`` between 3.0.0 and 3.1.2), which is what
:func:`_reset_mocap_welds` does; on MuJoCo 3, where the row has 11 entries, it is 3.0.0's own assignment. The
scripted experts' success with it is measured by ``benchmarks/expert_success.py --metaworld``.
"""

from types import ModuleType

import mujoco
import numpy as np

from lerobot_vgdp.envs.metaworld_tasks import INSTALL_HINT, MetaworldMissingError

# The weld parameters metaworld writes at reset (anchor, relative pose, torque scale), as in 3.0.0 and 3.1.x.
_MOCAP_WELD = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 5.0])


def _reset_mocap_welds(self) -> None:
    """metaworld 3.1.x's ``reset_mocap_welds``: the weld values go into the first entries of the model's row."""
    if self.model.nmocap > 0 and self.model.eq_data is not None:
        for i in range(self.model.eq_data.shape[0]):
            if self.model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
                self.model.eq_data[i, : len(_MOCAP_WELD)] = _MOCAP_WELD


def import_metaworld() -> ModuleType:
    """``metaworld``, with the weld reset above in place; a one-line error naming the extra when it is missing."""
    try:
        import metaworld
        from metaworld.sawyer_xyz_env import SawyerMocapBase
    except ImportError as error:
        raise MetaworldMissingError(INSTALL_HINT) from error
    SawyerMocapBase.reset_mocap_welds = _reset_mocap_welds
    return metaworld
