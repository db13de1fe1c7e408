"""UnzipEnv: the paper's unzipping task (Sec. IV) as a Gymnasium environment.

    from zipdpl.sim import UnzipEnv
    env = UnzipEnv()
    obs, info = env.reset(seed=0, options={"bag_state": "ii"})
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

One ``step`` is one control tick at 20 Hz (25 physics steps of 2 ms); an episode is 200 ticks (10 s,
the paper's trial time). The action is 8 joint targets: 7 arm angles (rad) and the gripper opening
(m, 0..0.085); targets beyond the joint limits are clipped to them. The arm receives its targets as
a real iiwa's joint position control does through an interpolating interface: within the tick the
servo's reference moves linearly from the last target to the new one (in 5 steps of 10 ms), no
faster than the joint's speed limit (ARM_SPEED_LIMIT), with the reference's velocity fed forward
(VELOCITY_FEEDFORWARD, low-passed over FEEDFORWARD_FILTER); the servos' torques are capped at the
iiwa 14's limits (sim/iiwa14_gripper.xml). Observations: ``image`` (64, 64,
3) uint8 from the wrist camera, ``tactile`` (2, 4, 4, 3) float32 in N (tactile.py), ``joints`` (8,)
float32 (7 arm angles, gripper opening). ``info``: progress (0..1 opened), success (progress reached
the end, ends the episode), load (N, force of the pads on the puller), load_max / load_mean (over
the episode so far), jammed, dropped (the puller left the grasp: ends the episode as a failure),
bag_state, plus the privileged state that the scripted expert uses (slider_s, puller_angle, lateral,
...).

Same seed and same actions give identical observations. Bad input raises ValueError naming it.
"""

import sys
import threading
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

from zipdpl.sim.bag_states import (
    BAG_STATES,
    BagCase,
    check_bag_state,
    sample_case,
    with_case,
)
from zipdpl.sim.tactile import TactileSensor
from zipdpl.sim.zipper import S_START, TeethPath, Zipper, ZipperParams

# bump whenever sim/*.xml or the physics in zipdpl/sim changes (stored in demos)
SCENE_VERSION = "2"
SCENE_XML = Path(__file__).resolve().parents[2] / "sim" / "unzip_scene.xml"

CONTROL_HZ = 20  # the paper's 20 Hz
EPISODE_TICKS = 200  # 10 s, the paper's trial time
LAW_EVERY = 5  # physics steps between updates of the zipper's resistance law (10 ms)
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
GRIPPER_STROKE = 0.085  # m, Robotiq 2F-85
# rad (m for the gripper): the observation space's slack beyond the limits
JOINT_MARGIN = np.float32(0.05)
SUCCESS_PROGRESS = 0.98  # opened to within 6 mm of the end stop
DROP_NORMAL = 0.2  # N: a pad touching with less than this has let go
DROP_TICKS = 3  # ... for 3 ticks (0.15 s) in a row: the puller is dropped
DROP_DISTANCE = 0.03  # m: puller centre this far from the tool centre point: dropped at once
SETTLE_STEPS = 120  # physics steps at reset while the fingers close on the puller (0.24 s)
OPEN_START = 0.005  # m: gripper opening at the start of the settle (the puller is 3 mm thick)
# m: each finger's servo aims this far inside the commanded opening: closed on the 3-mm puller, its
# 33000 N/m in series with the skin's 20000 N/m squeeze with 22 N per finger, at the low end of the
# 2F-85's 20-235 N (sim/iiwa14_gripper.xml; with 2 mm, 40 N, a 5 mrad tremor squeezed the puller
# out of the soft pads in 28 of 30 state-(i) trials)
GRIP_SQUEEZE = 0.0003
# KUKA's LBR iiwa brochure, as tabulated in Drake's iiwa_description README: 85, 85, 100, 75, 130,
# 135, 135 deg/s. The reference of each joint moves no faster than this (rad/s, (7,)).
ARM_SPEED_LIMIT = np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])
# Fraction of the interpolated reference's velocity fed forward through the servo's damping (a
# position controller with velocity feed-forward, as Drake models the iiwa's joint position
# control): 1 tracks a steady motion without the servo's lag of kv / kp times the speed.
VELOCITY_FEEDFORWARD = 1.0
# s: the fed-forward velocity is low-passed over about one tick (first order), so that a steady
# motion is fed forward in full while a tick-to-tick tremor of the commands is not amplified
# (unfiltered, a 5 mrad tremor cost 2 of 30 trials in (ii) and (iii); docs/simulation.md)
FEEDFORWARD_FILTER = 0.05
# Home pose: TCP 8 mm above and 8 mm ahead of the puller hinge at the slider's nominal start,
# gripper pointing down, fingers closing across the teeth. From TcpIK (ik.py);
# tests/sim/test_scene.py checks it.
HOME_Q = np.array([0.017624, 0.568113, -0.362093, -1.540791, 0.218687, 1.072872, 1.173537])
SLIDER_START = np.array([0.55, -0.14, 0.25])  # world, nominal place of the slider at progress 0


class UnzipEnv(gym.Env):
    """The unzipping task: pull the grasped puller along the teeth to open the bag within 10 s."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    def __init__(
        self, image_size: int = 64, render_mode: str | None = None, xml_path: str | Path = SCENE_XML
    ):
        """``image_size``: the wrist camera's images are image_size x image_size (the paper's
        64; a model takes the size it was configured with, a positive multiple of 4)."""
        whole = isinstance(image_size, int | np.integer) and not isinstance(image_size, bool)
        if not whole or image_size < 1:
            raise ValueError(
                f"image_size: expected an integer >= 1 (pixels; the models take 64), got "
                f"{image_size!r}"
            )
        image_size = int(image_size)
        self.model = mujoco.MjModel.from_xml_path(str(xml_path))
        most = min(self.model.vis.global_.offwidth, self.model.vis.global_.offheight)
        if image_size > most:
            raise ValueError(
                f"image_size: expected an integer of at most {most} (the scene's offscreen "
                f"buffer, {xml_path}), got {image_size}"
            )
        self.data = mujoco.MjData(self.model)
        self.render_mode = render_mode
        m = self.model
        self.n_substeps = round(1.0 / CONTROL_HZ / m.opt.timestep)  # 25
        self.arm_qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in ARM_JOINTS])
        self.finger_qadr = np.array(
            [m.jnt_qposadr[m.joint(n).id] for n in ("finger_l", "finger_r")]
        )
        self.arm_lo = m.jnt_range[[m.joint(n).id for n in ARM_JOINTS], 0]
        self.arm_hi = m.jnt_range[[m.joint(n).id for n in ARM_JOINTS], 1]
        self.tab_geom = m.geom("puller_tab").id
        self.taxel_geoms = np.nonzero(
            np.array([(m.geom(i).name or "").startswith("taxel_") for i in range(m.ngeom)])
        )[0]
        self.tcp_site = m.site("tcp").id
        # the servos' lag time kv / kp (s, (7,)): force = kp (ref - q) - kv qdot
        self.servo_lag = -m.actuator_biasprm[:7, 2] / m.actuator_gainprm[:7, 0]
        self._reference = HOME_Q.copy()  # (7,) rad: the arm servos' reference at the end of a tick
        self._velocity = np.zeros(7)  # (7,) rad/s: the fed-forward (low-passed) reference velocity
        self.zipper = Zipper(m)
        self.sensor = TactileSensor(m)
        self.image_size = image_size
        # renderers by (H, W): those of the main thread, and those of any other thread (a
        # widget's callback in Jupyter: ``_release_egl_context``)
        self._renderers: dict = {}
        self._renderers_elsewhere: dict = {}
        self._render_lock = threading.Lock()  # one thread at a time draws
        self.action_space = gym.spaces.Box(
            low=np.append(self.arm_lo, 0.0).astype(np.float32),
            high=np.append(self.arm_hi, GRIPPER_STROKE).astype(np.float32),
            dtype=np.float32,
        )
        self.observation_space = gym.spaces.Dict(
            {
                "image": gym.spaces.Box(0, 255, (image_size, image_size, 3), np.uint8),
                "tactile": gym.spaces.Box(-np.inf, np.inf, (2, 4, 4, 3), np.float32),
                # the joint limits are soft constraints: leave a margin for the measured angles
                "joints": gym.spaces.Box(
                    self.action_space.low - JOINT_MARGIN,
                    self.action_space.high + JOINT_MARGIN,
                    (8,),
                    np.float32,
                ),
            }
        )
        self.case: BagCase | None = None
        self.tick = 0
        self._done = True
        self._reset_once = False

    # ---- reset -----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """New trial; ``options={"bag_state": "i" | "ii" | "iii"}`` (default: drawn at random), and
        ``"case": {"f0": ..., "friction": ...}`` to set the zipper's resistance constants or the
        pads' friction by hand (``bag_states.with_case``; the rest of the case still comes from
        the seed)."""
        if options is not None and not isinstance(options, dict):
            raise ValueError(
                f"options: expected a dict such as {{'bag_state': 'ii'}} or None, got "
                f"{type(options).__name__} {options!r}"
            )
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"bag_state", "case"}
        if unknown:
            raise ValueError(
                f"unknown reset options {sorted(unknown)}: only 'bag_state' and 'case' are accepted"
            )
        state = options.get("bag_state")
        if state is None:
            state = BAG_STATES[int(self.np_random.integers(len(BAG_STATES)))]
        check_bag_state(state)
        case = sample_case(state, self.np_random)  # drawn whole first: the seed fixes the rest
        if options.get("case") is not None:
            case = with_case(case, options["case"])
        self.case = case
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        m.geom_friction[self.tab_geom, 0] = case.friction
        m.geom_friction[self.taxel_geoms, 0] = case.friction
        d.qpos[self.arm_qadr] = HOME_Q
        d.ctrl[:7] = HOME_Q
        self._reference = HOME_Q.copy()
        self._velocity = np.zeros(7)
        d.qpos[self.finger_qadr] = OPEN_START / 2
        d.ctrl[7:9] = OPEN_START / 2 - GRIP_SQUEEZE
        # bag placement: yaw about the slider's start, shifts along the teeth and in height
        start = SLIDER_START + np.array([0.0, case.shift_along, case.shift_up])
        path0 = TeethPath(np.zeros(3), case.yaw, case.bend)
        origin = start - (path0.point(S_START) - path0.origin)
        path = TeethPath(origin, case.yaw, case.bend)
        params = ZipperParams(f0=case.f0, mu_b=case.mu_b, mu_t=case.mu_t)
        self.zipper.reset(d, path, params, case.puller_angle)
        # square the puller to the pads: the slider starts twisted by -yaw on the teeth
        t = path.tangent(S_START)
        d.qpos[self.zipper.twist_qpos] = -np.arctan2(-t[0], t[1])
        self.zipper.locked = True
        mujoco.mj_forward(m, d)
        ramp = SETTLE_STEPS // 2
        for k in range(0, SETTLE_STEPS, LAW_EVERY):
            d.ctrl[7:9] = OPEN_START / 2 * max(0.0, 1.0 - (k + LAW_EVERY) / ramp) - GRIP_SQUEEZE
            mujoco.mj_step(m, d, LAW_EVERY)
            r = self.sensor.read(m, d)
            self.zipper.update(d, r.force_on_puller, r.centroid)
        self.zipper.locked = False
        self.tick = 0
        self._done = False
        self._reset_once = True
        self._lost_ticks = 0
        self._loads: list[float] = []
        self.reading = self.sensor.read(m, d)
        self._progress = self.zipper.progress(d)
        return self._obs(), self._info(dropped=False)

    # ---- step ------------------------------------------------------------------------------
    def step(self, action):
        """One 50-ms control tick. ``action``: (8,) joint targets (7 arm angles in rad, gripper
        opening in m); targets beyond the joint limits (and the 0..85 mm stroke) are clipped to
        them."""
        if self._done:
            raise ValueError(
                "step() called after the episode ended (or before reset()): call reset()"
            )
        a = np.asarray(action)
        if a.dtype.kind not in "iuf":  # not complex (its imaginary part), bool or text
            raise ValueError(
                f"action: expected real numbers (8 joint targets in rad, m), got dtype {a.dtype}"
            )
        a = a.astype(np.float64)
        if a.shape != (8,):
            raise ValueError(
                f"action must have shape (8,) (7 arm targets + gripper), got {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains NaN or inf: {a}")
        a = np.clip(a, self.action_space.low, self.action_space.high)
        m, d = self.model, self.data
        d.ctrl[7:9] = a[7] / 2 - GRIP_SQUEEZE
        for ctrl in self.arm_controls(a[:7]):
            d.ctrl[:7] = ctrl
            mujoco.mj_step(m, d, LAW_EVERY)
            r = self.sensor.read(m, d)
            self.zipper.update(d, r.force_on_puller, r.centroid)
        if not np.all(np.isfinite(d.qpos)):
            raise RuntimeError("simulation became unstable (NaN in qpos)")
        self.zipper.place_teeth(d)
        self.reading = r
        self.tick += 1
        load = float(np.linalg.norm(r.force_on_puller))
        self._loads.append(load)
        if r.normal.min() < DROP_NORMAL:
            self._lost_ticks += 1
        else:
            self._lost_ticks = 0
        tab = d.geom_xpos[self.tab_geom]
        far = np.linalg.norm(tab - d.site_xpos[self.tcp_site]) > DROP_DISTANCE
        dropped = self._lost_ticks >= DROP_TICKS or far
        progress = self.zipper.progress(d)
        reward = progress - self._progress
        self._progress = progress
        success = progress >= SUCCESS_PROGRESS and not dropped
        terminated = bool(success or dropped)
        truncated = bool(self.tick >= EPISODE_TICKS and not terminated)
        self._done = terminated or truncated
        return self._obs(), float(reward), terminated, truncated, self._info(dropped)

    def arm_controls(self, target: np.ndarray) -> list[np.ndarray]:
        """The arm servos' controls (7,) for each 10-ms part of one tick toward ``target`` (7,) rad
        (within the joint limits): the interpolating interface. The reference moves linearly from
        the last tick's reference toward the target, at most at ARM_SPEED_LIMIT (what it does not
        reach this tick it goes on toward in the next); its velocity v_ref, low-passed with the time
        constant FEEDFORWARD_FILTER, is fed forward through the servo's damping (kv/kp * ff * v:
        the servo's force is then kp (ref - q) + kv (ff v - qdot)). Advances the reference and the
        filter: call once per tick."""
        dt = self.n_substeps * self.model.opt.timestep  # 0.05 s
        start = self._reference
        move = np.clip(target - start, -ARM_SPEED_LIMIT * dt, ARM_SPEED_LIMIT * dt)  # (7,) rad
        self._velocity += (move / dt - self._velocity) * (dt / (FEEDFORWARD_FILTER + dt))
        lead = VELOCITY_FEEDFORWARD * self.servo_lag * self._velocity  # (7,) rad
        n = self.n_substeps // LAW_EVERY  # 5
        self._reference = start + move
        return [start + move * (k / n) + lead for k in range(1, n + 1)]

    # ---- observation and info --------------------------------------------------------------
    def joints(self) -> np.ndarray:
        d = self.data
        return np.append(d.qpos[self.arm_qadr], d.qpos[self.finger_qadr].sum()).astype(np.float32)

    def _obs(self):
        return {
            "image": self.render_view("wrist", self.image_size),
            "tactile": self.reading.tactile.copy(),
            "joints": self.joints(),
        }

    def _info(self, dropped: bool) -> dict:
        d, z = self.data, self.zipper
        loads = self._loads or [float(np.linalg.norm(self.reading.force_on_puller))]
        progress = z.progress(d)
        return {
            "progress": progress,
            "success": bool(progress >= SUCCESS_PROGRESS and not dropped),
            "load": loads[-1],
            "load_max": float(np.max(loads)),
            "load_mean": float(np.mean(loads)),
            "jammed": bool(z.jammed(d)),
            "dropped": bool(dropped),
            "bag_state": self.case.bag_state,
            "tick": self.tick,
            "time": self.tick / CONTROL_HZ,
            "slider_s": z.slider_s(d),
            "puller_angle": z.puller_angle(d),
            "lateral": z.lateral(d),
            "resistance": z.resistance,
            "binding": z.binding,
            "pad_normal": self.reading.normal.copy(),
        }

    # ---- rendering -------------------------------------------------------------------------
    def render_view(self, camera: str = "wrist", size=256) -> np.ndarray:
        """RGB image (H, W, 3) uint8 from ``camera`` ("wrist" or "birdseye"); ``size`` int or (H,
        W). Does not change the 64x64 observation."""
        if camera not in ("wrist", "birdseye"):
            raise ValueError(f"unknown camera {camera!r}: use 'wrist' or 'birdseye'")
        h, w = (size, size) if np.isscalar(size) else tuple(size)
        key = (int(h), int(w))
        main = threading.current_thread() is threading.main_thread()
        with self._render_lock:
            renderers = self._renderers if main else self._renderers_elsewhere
            if key not in renderers:
                try:
                    renderers[key] = mujoco.Renderer(self.model, height=key[0], width=key[1])
                except mujoco.FatalError as e:
                    raise RuntimeError(
                        f"cannot render offscreen ({e}). MUJOCO_GL must be set before mujoco is "
                        "first imported: import zipdpl.sim before mujoco, or export MUJOCO_GL=egl"
                    ) from e
            rnd = renderers[key]
            rnd.update_scene(self.data, camera=camera)
            image = rnd.render().copy()
            if not main:
                _release_egl_context()
        return image

    def render(self):
        """Gymnasium render: the bird's-eye view, 240 x 320."""
        return self.render_view("birdseye", (240, 320))

    def close(self):
        with self._render_lock:
            # the main thread's contexts stay current there: only that thread can free them
            main = threading.current_thread() is threading.main_thread()
            for r in self._renderers_elsewhere.values():
                r.close()
                _release_egl_context()
            self._renderers_elsewhere.clear()
            if main:
                for r in self._renderers.values():
                    r.close()
                self._renderers.clear()


def _release_egl_context() -> None:
    """Leave no EGL context current in this thread. A GL context is current in one thread at a
    time, and MuJoCo's renderer leaves it current where it last drew. A widget's callback in
    Jupyter runs in another thread than the notebook's cells (ipykernel 7): with the cells'
    renderer its first picture failed with EGL_BAD_ACCESS (found by tests/test_browser.py). So
    other threads draw with renderers of their own, released after each picture, so that any
    thread may draw or free them next (``Renderer.render`` makes its context current on every
    call). The main thread keeps its contexts current: no release on the simulator's hot path."""
    egl = sys.modules.get("mujoco.egl")
    if egl is None or egl.EGL_DISPLAY is None or not egl.EGL.eglGetCurrentContext():
        return  # another GL back end, or nothing current
    egl.EGL.eglMakeCurrent(
        egl.EGL_DISPLAY, egl.EGL.EGL_NO_SURFACE, egl.EGL.EGL_NO_SURFACE, egl.EGL.EGL_NO_CONTEXT
    )
