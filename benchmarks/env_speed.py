"""Environment steps per second for every ``cce/`` id, and the Husky's overhead over raw physics.

For each Husky id the same episodes are also stepped "raw": the wheel-speed targets the env
sent are replayed from the same initial state with one motor command and ``SUBSTEPS``
``stepSimulation`` calls per step, and no env logic at all. The ratio ``env / raw`` is the
fraction of physics speed the env keeps (target >= 0.9). Env figures include the wrappers
``gym.make`` adds (time limit, order enforcing, passive checker) and the resets at episode
ends (the raw figure excludes them); actions are uniform random, seeded.

Times are CPU times of this process (``time.process_time``), so that other jobs on a shared
machine do not count; env and raw runs alternate, and the medians over the repeats are shown
(the ratio is the median of the paired ratios).

Usage::

    python benchmarks/env_speed.py [--steps 2000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym

import cce_envs
from cce_envs.husky import SUBSTEPS, WHEEL_TORQUE_LIMIT
from cce_experiments.speed import env_steps_per_second


def _actions(env: gym.Env, steps: int) -> list:
    # The actions of cce_experiments.speed.env_steps_per_second: the same seed, the same draws.
    env.action_space.seed(0)
    return [env.action_space.sample() for _ in range(steps)]


def raw_physics_steps_per_second(env_id: str, steps: int) -> float:
    """The same episodes with the env logic removed: only motor commands and physics steps.

    An untimed pass through the env records the wheel-speed targets it sends; the world is
    then reset to the same state and the targets are replayed, so the physics does exactly
    the same work as in :func:`env_steps_per_second`.
    """
    env = gym.make(env_id)
    husky = env.unwrapped
    actions = _actions(env, steps)
    episodes: list[list[tuple]] = [[]]

    env.reset(seed=0)
    send = husky._set_motors

    def recording_send(body, joints, mode, targetVelocities, forces):
        episodes[-1].append(targetVelocities)
        send(body, joints, mode, targetVelocities=targetVelocities, forces=forces)

    husky._set_motors = recording_send
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
            episodes.append([])
    husky._set_motors = send

    client = husky.bullet_client
    step_simulation, set_motors = client.stepSimulation, client.setJointMotorControlArray
    robot, wheels, mode = husky.robot_id, husky.wheel_joints, client.VELOCITY_CONTROL
    forces = [WHEEL_TORQUE_LIMIT] * len(wheels)
    env.reset(seed=0)
    elapsed = 0.0
    for i, targets in enumerate(episodes):
        if i > 0:
            env.reset()  # untimed: resets are part of the env, not of the physics
        start = time.process_time()
        for target in targets:
            set_motors(robot, wheels, mode, targetVelocities=target, forces=forces)
            for _ in range(SUBSTEPS):
                step_simulation()
        elapsed += time.process_time() - start
    env.close()
    return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per measurement")
    parser.add_argument("--repeats", type=int, default=5, help="repeats; medians are shown")
    args = parser.parse_args()

    print(f"{'id':<26}{'env steps/s':>14}{'raw physics/s':>16}{'env/raw':>10}")
    for env_id in cce_envs.ENV_IDS:
        env_rates, raw_rates = [], []
        for _ in range(args.repeats):  # alternated, so both see the same machine state
            env_rates.append(env_steps_per_second(env_id, args.steps))
            if env_id.startswith("cce/Husky"):
                raw_rates.append(raw_physics_steps_per_second(env_id, args.steps))
        env_rate = statistics.median(env_rates)
        if raw_rates:
            ratio = statistics.median(e / r for e, r in zip(env_rates, raw_rates, strict=True))
            raw_rate = statistics.median(raw_rates)
            print(f"{env_id:<26}{env_rate:>14.0f}{raw_rate:>16.0f}{ratio:>10.3f}")
        else:
            print(f"{env_id:<26}{env_rate:>14.0f}{'-':>16}{'-':>10}")


if __name__ == "__main__":
    main()
