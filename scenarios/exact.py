"""Stage 2 from where the agent really went ("exact" mode, which no anchor offers).

NAVSIM's stage 2 starts from pre-computed follow-up states near the *expert's* endpoint and weights them by
their distance to the agent's planned endpoint. Here stage 2 starts from the state the agent's own stage-1 plan
actually reached after 4 s of tracking, with the world simulated on: reactive IDM traffic that responded to the
agent for 4 s, then 4 s more while the ego holds its speed and heading (the traffic needs a future to replay).

Approximations, stated: agent tracks are extended beyond the scene's 4 s horizon at constant velocity before the
IDM takes them over; traffic lights hold their last logged state; the map is the original scene's (100 m around its
start); the synthetic scenes' "human" future is a constant-velocity continuation (stage 2 has no human filter).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from evalkit.core import constants as C
from evalkit.core.scene import AGENT_T0_INDEX, LIGHT_NUM_SAMPLES, Scene, SceneIdentity, SceneRole, TrafficLight
from evalkit.core.traffic import TrafficInput, reactive_idm
from evalkit.core.types import StateIndex as S
from evalkit.scenarios.followups import NOW_STEP, PREV_STEP, ROLLOUT_STATES, synthetic_parts

EXTRA_STEPS = ROLLOUT_STATES - C.NUM_SIM_STATES  # 40 steps beyond the scene's 4 s


def _extended_input(scene: Scene) -> TrafficInput:
    base = TrafficInput.from_scene(scene)
    n, t_len = base.x.shape
    need = AGENT_T0_INDEX + ROLLOUT_STATES
    x, y = np.zeros((n, need)), np.zeros((n, need))
    heading, speed, valid = np.zeros((n, need)), np.zeros((n, need)), np.zeros((n, need), bool)
    x[:, :t_len], y[:, :t_len], heading[:, :t_len], speed[:, :t_len], valid[:, :t_len] = (
        base.x,
        base.y,
        base.heading,
        base.speed,
        base.valid,
    )
    dt = (np.arange(need - t_len) + 1) * C.SIM_DT_S
    for i in range(n):
        seen = np.flatnonzero(base.valid[i])
        if not len(seen) or seen[-1] != t_len - 1:
            continue  # gone before the horizon: stays gone
        last = seen[-1]
        x[i, t_len:] = base.x[i, last] + np.cos(base.heading[i, last]) * base.speed[i, last] * dt
        y[i, t_len:] = base.y[i, last] + np.sin(base.heading[i, last]) * base.speed[i, last] * dt
        heading[i, t_len:], speed[i, t_len:], valid[i, t_len:] = base.heading[i, last], base.speed[i, last], True
    lights = np.concatenate([base.light_states, np.repeat(base.light_states[:, -1:], EXTRA_STEPS, axis=1)], axis=1)
    return dataclasses.replace(
        base,
        x=x,
        y=y,
        heading=heading,
        speed=speed,
        valid=valid,
        t0_index=AGENT_T0_INDEX,
        scene_map=scene.map,
        light_states=lights,
    )


def _hold_speed(states: np.ndarray) -> np.ndarray:
    out = np.zeros((ROLLOUT_STATES, states.shape[1]))
    out[: C.NUM_SIM_STATES] = states
    last = states[-1]
    dt = (np.arange(EXTRA_STEPS) + 1) * C.SIM_DT_S
    v = last[S.VELOCITY_X]
    out[C.NUM_SIM_STATES :, S.X] = last[S.X] + np.cos(last[S.HEADING]) * v * dt
    out[C.NUM_SIM_STATES :, S.Y] = last[S.Y] + np.sin(last[S.HEADING]) * v * dt
    out[C.NUM_SIM_STATES :, S.HEADING] = last[S.HEADING]
    out[C.NUM_SIM_STATES :, S.VELOCITY_X] = v
    return out


def _shifted_lights(scene: Scene, step: int) -> tuple[TrafficLight, ...]:
    idx = np.minimum(np.arange(LIGHT_NUM_SAMPLES) + step // 5, LIGHT_NUM_SAMPLES - 1)
    return tuple(dataclasses.replace(light, states=light.states[idx]) for light in scene.traffic_lights)


def exact_followups(scene: Scene, agent_states: np.ndarray) -> tuple[Scene, Scene]:
    """The (now, prev) stage-2 scenes at +4.0 s and +3.5 s of the agent's own simulated rollout (41, 11)."""
    ego81 = _hold_speed(agent_states)
    frames = reactive_idm(_extended_input(scene), ego81)
    v_end = float(ego81[NOW_STEP, S.VELOCITY_X])
    cv_future = np.column_stack([v_end * 0.5 * np.arange(1, 9), np.zeros(8), np.zeros(8)])
    out = []
    ident = scene.identity
    for step, role, suffix in (
        (NOW_STEP, SceneRole.SYNTHETIC_NOW, "exact-now"),
        (PREV_STEP, SceneRole.SYNTHETIC_PREV, "exact-prev"),
    ):
        ego, agents, _ = synthetic_parts(ego81, frames, step, cv_future)
        ego = dataclasses.replace(ego, driving_command=scene.ego.driving_command)
        token = f"{ident.token}-{suffix}"
        new_ident = SceneIdentity(
            token,
            ident.log_id,
            ident.timestamp_us + step * 100_000,
            ident.family,
            ident.difficulty,
            ident.split,
            role,
            original_token=ident.token,
            previous_token=f"{ident.token}-exact-prev" if step == NOW_STEP else None,
            tags=ident.tags + ("exact",),
            recorded=ident.recorded,
        )
        out.append(Scene(new_ident, scene.map, _shifted_lights(scene, step), agents, ego, {"exact_from": ident.token}))
    return out[0], out[1]
