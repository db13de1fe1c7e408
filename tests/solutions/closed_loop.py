"""Solutions to notebook 08's exercises (kept out of the notebook)."""

import numpy as np


def my_rollout(env, policy, seed, bag_state, max_ticks=None):
    """One closed-loop trial -> (success, progress after each tick)."""
    obs, info = env.reset(seed=seed, options={"bag_state": bag_state})
    policy.reset()  # a new trial: the model's LSTM state starts from zero
    progress = []
    while True:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        progress.append(info["progress"])
        if terminated or truncated or (max_ticks is not None and info["tick"] >= max_ticks):
            break
    return bool(info["success"]), progress


def my_summary(rows):
    """Trial rows -> {state: {success_rate, load_max, load_mean}} for each state and "all"."""
    states = [s for s in ("i", "ii", "iii") if any(r["bag_state"] == s for r in rows)]
    out = {}
    for name in [*states, "all"]:
        rs = [r for r in rows if name == "all" or r["bag_state"] == name]
        ok = [r for r in rs if r["success"]]  # Table II: successful trials only
        out[name] = {
            "success_rate": len(ok) / len(rs),
            "load_max": float(np.mean([r["load_max"] for r in ok])) if ok else None,
            "load_mean": float(np.mean([r["load_mean"] for r in ok])) if ok else None,
        }
    return out


def my_tick(model, bounds, command_offset, obs, state):
    """One control tick: the observation -> the (8,) joint targets in rad and m, and the state."""
    import torch

    image = bounds.scale_image(obs["image"])[None]  # (1, 3, H, W) in [0, 1]
    joints = bounds.scale_joints(obs["joints"], clip=True)[None]  # (1, 8), clipped to [0, 1]
    tactile = bounds.scale_tactile(obs["tactile"], clip=True)[None]  # (1, 6, 4, 4)
    with torch.no_grad():
        out = model.step(image, tactile, joints, state)  # the LSTM state carried in and out
    target = bounds.unscale_joints(out.joints[0]) + command_offset  # (8,) rad, m
    return target.numpy(), out.state
