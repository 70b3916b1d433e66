"""The MuJoCo simulator: the Franka model, scenes, the RGB-D renderer, tasks, randomization levels, scripted experts
and the gym env behind ``vgdp_franka``; the robot's MuJoCo backend and its simulated camera use the same model and
renderer.

Headless rendering: MuJoCo picks its OpenGL backend once, when ``mujoco`` is first imported, and with
``MUJOCO_GL`` unset it picks GLFW, which dies without an X display ("DISPLAY environment variable is missing").
Users run ``lerobot-eval --env.type=vgdp_franka`` on headless machines without knowing that, so importing this
package (which every ``lerobot_vgdp.sim.*`` import does first, before any module here imports MuJoCo) sets
``MUJOCO_GL=egl`` when it is unset and there is no ``DISPLAY``. An explicit ``MUJOCO_GL`` is always kept.
``import lerobot_vgdp`` never imports this package, so it leaves ``MUJOCO_GL`` alone.
"""

import os

if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")
