"""The paper's three tasks under ids basil-gp has never seen, for ``bench/from_scratch.py``.

Gymnasium's own classes, registered again as ``UnseenCartPole-v1``,
``UnseenMountainCar-v0`` and ``UnseenAcrobot-v1``: no profile, no native kernel, so
basil-gp treats each as a task a user brings (the Gymnasium path, threshold sets from
random rollouts, the derived defaults) on a task whose good answers are known::

    cd bench && python from_scratch.py --task unseen_envs:UnseenMountainCar-v0 --seeds 3
"""

import gymnasium as gym

CLASSIC = "gymnasium.envs.classic_control"
for name, entry, limit in [
    ("UnseenCartPole-v1", "cartpole:CartPoleEnv", 500),
    ("UnseenMountainCar-v0", "mountain_car:MountainCarEnv", 200),
    ("UnseenAcrobot-v1", "acrobot:AcrobotEnv", 500),
]:
    if name not in gym.registry:
        gym.register(name, entry_point=f"{CLASSIC}.{entry}", max_episode_steps=limit)
