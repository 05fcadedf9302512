"""The MuJoCo twin as a :class:`Plant`: motor voltages in, chassis pose out, contact physics in between.

B runs advance together: one ``mujoco.batch.Batch`` (MuJoCo's own thread pool over one state row per run,
bit-identical to one ``MjData`` per run at any thread count), each run on its own ``MjModel`` (built from its
``Params``, copied per run so that a payload change on run i leaves run j alone). What the plant reads back
(pose, velocities, wheel speeds, contact slip) comes from the batch's bound arrays in numpy, for the whole
batch at once; the only Python per physics step is the disturbance write and the batch call. On one thread a
compiled chunk loop steps each run's own ``MjData`` instead, with the same arithmetic compiled
(:meth:`kernel_args`, :mod:`mecanum_twin.plants.mujoco.kernels`), its state through the batch rows.

Conventions are the paper's: pose ``(x, y, theta)`` with ``theta = psi + pi/2`` (``psi`` the chassis yaw,
eq. 1), the disturbance ``delta(t)`` of eq. (26) a world-frame generalized force ``(F_x, F_y, M_z)`` on the
chassis.
"""
from __future__ import annotations

import copy
import math
import os
import sys
import time
from collections.abc import Sequence

import mujoco
import mujoco.batch
import numpy as np

from mecanum_twin.blocks.base import check_options
from mecanum_twin.plants.mujoco import kernels as _kt
from mecanum_twin.model.kinematics import wheel_speeds
from mecanum_twin.io.machine import usable_cpus
from mecanum_twin.model.params import Params, as_batch
from mecanum_twin.plants.mujoco.options import MUJOCO_MAX_STEP, MUJOCO_OPTIONS
from mecanum_twin.plants.base import Plant, PlantInfo, payload_rows, per_run
from mecanum_twin.plants.mujoco.model import ROLLER_SENSOR_DIM, build_model, delay_samples, payload_inertia

DELTA_BLOCK = 1000  # physics steps of delta(t) evaluated per call of each run's disturbance
SETTLE_TIME = 0.1   # [s] of zero-voltage stepping in reset() to let the contacts take the weight


def _yaw(quat: np.ndarray) -> np.ndarray:
    """Yaw of unit quaternions ``(B, 4)`` (w, x, y, z)."""
    return _kt.quat_yaw_rows(quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3])


def _world_z_row(quat: np.ndarray) -> np.ndarray:
    """Third row of the rotation matrix of ``quat`` (B, 4): ``R^T e_z``, the world z axis in the body frame."""
    w, x, y, z = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    return np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)


def default_threads(batch_size: int) -> int:
    return max(1, min(batch_size, usable_cpus()))


class MujocoPlant(Plant):
    """Digital twin on MuJoCo (docs/twin.md), a batch of ``len(params)`` runs (the batch convention of
    ``base.py``: one ``Params`` is a batch of one).

    ``physics_step`` [s]: MuJoCo's time step, exact (at most :data:`MUJOCO_MAX_STEP`): every control period
    given to :meth:`step` must be a whole number of them; also available as :attr:`h`. ``options``
    (:data:`MUJOCO_OPTIONS`) go to the model builder: ``fidelity`` (``"default"`` | ``"fast"``, docs/twin.md)
    and, for diagnostics, ``integrator``, ``impratio``, ``noslip_iterations``, ``iterations``, ``rollers``;
    ``actuator`` (``"general"`` | ``"dcmotor"``) and ``lifted`` (docs/twin.md, "Effects"); the defaults are the
    documented model. ``threads``: the batch's thread pool (default: the CPUs this
    process may use, at most B). ``models[i]`` is run i's ``MjModel``; ``data(i)`` gives its state as an
    ``MjData``."""

    OPTIONS = MUJOCO_OPTIONS
    kernel = staticmethod(_kt.twin_step)   # the compiled chunk loop's step (kernels/twin.py: the contract)
    RUNS_PER_THREAD = 1      # one run's engine steps outweigh a part's per-chunk Python work
    POOL_THREADS = True      # ``threads``: MuJoCo's pool
    # the plant series the compiled loop logs itself for the kept runs: (series or group, member, width)
    KERNEL_SERIES = (("wheel_speed", None, 4), ("slip", None, 4), ("diagnostics", "chassis_height", 1),
                     ("diagnostics", "chassis_tilt", 1))

    def __init__(self, params: Params | Sequence[Params], disturbances, *, physics_step: float = 1e-3,
                 view: bool = False, threads: int | None = None, **options):
        self.params = as_batch(params)
        B = len(self.params)
        self.disturbances = per_run(disturbances, B)
        # the options given, checked; an unset one (default None) is the model builder's own default
        self.options = {k: v for k, v in check_options(type(self), options).items() if v is not None}
        self.h = float(physics_step)
        if not 0.0 < self.h <= MUJOCO_MAX_STEP * (1 + 1e-12):
            raise ValueError(f"physics_step must be in (0, {MUJOCO_MAX_STEP:g}] s, got {physics_step}")
        built: dict[Params, mujoco.MjModel] = {}
        # motor delays: every run's motors get the longest history (one state layout for the batch)
        nsample = max(delay_samples(p.motor_delay, self.h) if p.motor_delay > 0.0 else 0 for p in self.params)
        history = {"nsample": nsample} if nsample else {}
        for p in self.params:
            if p not in built:
                built[p] = build_model(p, timestep=self.h, **self.options, **history)
        self.models = [copy.copy(built[p]) for p in self.params]   # one per run: payload is per run
        m = self.model = self.models[0]
        self.threads = default_threads(B) if threads is None else int(threads)
        self.batch = b = mujoco.batch.Batch(m, B, self.threads)
        b.set_models(self.models)
        self._qpos, self._qvel, self._ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self._xfrc, self._time = b.bind("xfrc_applied"), b.bind("time")
        self._sens, self._cvel, self._subtree_com = b.bind("sensordata"), b.bind("cvel"), b.bind("subtree_com")
        self._history = b.bind("history") if m.nhistory else None   # the actuators' delay lines (motor_delay)
        self.chassis_id = m.body("chassis").id
        self.payload_id = m.body("payload").id
        self._wheel_dof = np.array([m.jnt_dofadr[m.joint(f"wheel{i}").id] for i in range(1, 5)])
        self._wheel_qpos = np.array([m.jnt_qposadr[m.joint(f"wheel{i}").id] for i in range(1, 5)])
        nr = m.nsensordata // (4 * ROLLER_SENSOR_DIM)
        # roller body of each contact sensor (wheel-major, as model._add_contact_sensors orders them)
        self._roller_body = np.array([[m.body(f"wheel{i}_roller{k}").id for k in range(nr)] for i in range(1, 5)])
        self._roller_body_flat = self._roller_body.ravel()
        self._root = m.body_rootid[self._roller_body[0, 0]]
        # the twin kernels' sizes (kernels/twin.py ``dims``; the physics steps per period set per call)
        self._dims = np.array([0, self.chassis_id, self._root, 4, nr, ROLLER_SENSOR_DIM, m.nq, m.nv, m.nu,
                               m.nsensordata, m.nbody], np.int64)
        # the kernels' view of the batch's own rows (contact_slip on the Python path): each run's row address
        rows = np.zeros((_kt.A_SUBTREE_COM + 1, B), np.uint64)
        for a, arr in ((_kt.A_QPOS, self._qpos), (_kt.A_QVEL, self._qvel), (_kt.A_SENSOR, self._sens),
                       (_kt.A_CVEL, self._cvel), (_kt.A_SUBTREE_COM, self._subtree_com)):
            if not arr[0].flags.c_contiguous:      # MuJoCo's Batch lays each run's field out contiguously
                raise RuntimeError("mujoco.batch.Batch binds a field's row non-contiguously: kernels/twin.py needs it")
            rows[a] = arr.ctypes.data + arr.strides[0] * np.arange(B, dtype=np.uint64)
        self._rows = _kt.TwinView(addr=rows, dims=self._dims, wheel_dof=self._wheel_dof,
                                  roller_body=self._roller_body_flat, wheel_qpos=self._wheel_qpos)
        self._r = np.array([p.r for p in self.params])
        self._dblock: np.ndarray | None = None   # (B, K, 3) disturbance evaluated ahead (see _delta)
        self._mirror = None                      # the compiled loop's MjData per run (kernel_args)
        self._cursor = np.zeros(1, np.int64)     # the block row of its next physics step (kernel_span)
        self._dt0 = 0.0
        self._theta = np.zeros(B)
        self._all = np.arange(B)
        self.engine_time_s = 0.0   # wall time inside MuJoCo's step calls (reset's settling included)
        self.viewer = self._vdata = None
        if view:
            if B != 1:
                raise ValueError("view=True shows one run: give a batch of one")
            self._vdata = mujoco.MjData(m)
            self.viewer = _open_viewer(m, self._vdata)
        self.reset(np.tile([0.0, 0.0, math.pi / 2], (B, 1)), np.zeros((B, 3)))

    # --- state ----------------------------------------------------------------------------------------
    def reset(self, q, q_v, *, wheel_angles=None) -> None:
        """Pose ``q[i] = (x, y, theta)``, velocity ``q_v[i]`` (world), both (B, 3). Each robot is dropped onto
        its wheels from touching height and settled for ``SETTLE_TIME`` at zero voltage; then x, y, yaw are put
        back to ``q`` (the floor is flat, so the settled contact state is unchanged) and the velocities are
        set: chassis to ``q_v``, wheels to ``E R(theta)^-1 q_v`` (rolling without slip), rollers at rest.
        ``wheel_angles`` (B, 4) [rad] sets the wheels' roller phases (default all 0, i.e. in phase)."""
        B = self.batch_size
        q = np.broadcast_to(np.asarray(q, float), (B, 3))
        q_v = np.broadcast_to(np.asarray(q_v, float), (B, 3))
        b, qpos, qvel = self.batch, self._qpos, self._qvel
        b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        if self._history is not None:   # motor delay: the reset ring buffer (zero voltage at -n h .. -h)
            hist0 = self._history.copy()
        psi = q[:, 2] - math.pi / 2
        qpos[:, 0:2] = q[:, :2]
        qpos[:, 2] = self._r
        qpos[:, 3:7] = np.stack([np.cos(psi / 2), 0 * psi, 0 * psi, np.sin(psi / 2)], -1)
        if wheel_angles is not None:
            qpos[:, self._wheel_qpos] = np.broadcast_to(np.asarray(wheel_angles, float), (B, 4))
        t0 = time.perf_counter()
        b.step(nstep=max(1, round(SETTLE_TIME / self.h)))
        self.engine_time_s += time.perf_counter() - t0
        qpos[:, 0:2] = q[:, :2]
        a = (psi - _yaw(qpos[:, 3:7])) / 2      # re-apply the yaw: rotate about world z, keep roll/pitch
        c, s = np.cos(a), np.sin(a)
        w, x, y, z = qpos[:, 3:7].T.copy()
        qpos[:, 3:7] = np.stack([c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w], -1)
        qvel[:] = 0.0
        qvel[:, 0:2] = q_v[:, :2]
        qvel[:, 3:6] = _world_z_row(qpos[:, 3:7]) * q_v[:, 2:3]
        for i, p in enumerate(self.params):
            qvel[i, self._wheel_dof] = wheel_speeds(p, q[i, 2], q_v[i])
        self._time[:] = 0.0
        self._ctrl[:] = 0.0
        if self._history is not None:   # the settling's samples carry times up to SETTLE_TIME: back to t = 0's
            self._history[:] = hist0
        self._xfrc[:] = 0.0
        b.forward()
        self._theta = q[:, 2].astype(float).copy()
        self._dblock = None
        self._mirror = None

    def step(self, U, t: float, dt: float, active: np.ndarray | None = None) -> None:
        """Hold voltages ``U`` (B, 4) for ``dt`` (``round(dt/h)`` physics steps); ``delta(t)`` is applied to
        each chassis every physics step as world-frame force (F_x, F_y, 0) and torque (0, 0, M_z) at its COM.
        Runs with ``active[i]`` false are not stepped (their state stays as it was), nor a run whose voltages
        are beyond :data:`~mecanum_twin.plants.mujoco.kernels.CTRL_LIMIT` or not finite: its heading turns NaN,
        so the loop stops it as diverged, and MuJoCo never sees the voltage."""
        n = round(dt / self.h)
        if n < 1 or abs(n * self.h - dt) > 1e-9 * max(1.0, dt):
            raise ValueError(f"dt={dt} must be a positive multiple of the physics step {self.h}")
        active = self._refuse(U, active)
        ids = None if active is None or np.all(active) else self._all[np.asarray(active, bool)]
        if ids is not None and len(ids) == 0:
            return
        sel = slice(None) if ids is None else ids
        self._ctrl[sel] = np.asarray(U, float)[sel]
        blk, j = self._delta(t, n)
        f = self._xfrc[:, self.chassis_id]
        b = self.batch
        engine = 0.0
        for k in range(j, j + n):
            f[sel, 0:2] = blk[sel, k, 0:2]
            f[sel, 5] = blk[sel, k, 2]
            t0 = time.perf_counter()
            b.step(ids)
            engine += time.perf_counter() - t0
        self.engine_time_s += engine
        self._theta[sel] = _kt.unwrapped(self._theta[sel], _yaw(self._qpos[sel, 3:7]) + math.pi / 2)
        if self.viewer is not None:
            if not self.viewer.is_running():
                raise RuntimeError("viewer closed")
            b.get_data(0, self._vdata)
            mujoco.mj_forward(self.model, self._vdata)
            self.viewer.sync()

    def _refuse(self, U, active):
        """``active`` less the active runs whose voltages ``U`` the kernels' ``refused`` would refuse (their
        heading set to NaN); ``active`` itself when there are none."""
        ok = np.abs(np.asarray(U, float)).max(1) <= _kt.CTRL_LIMIT      # NaN fails the test
        if ok.all():
            return active
        act = np.ones(self.batch_size, bool) if active is None else np.asarray(active, bool)
        self._theta[act & ~ok] = math.nan
        return act & ok

    def _delta(self, t: float, n: int) -> tuple[np.ndarray, int]:
        """Each run's delta at the n physics-step times from t: ``(block (B, K, 3), first index)``.

        The disturbances are functions of time (vectorized over it), so they are evaluated ahead for
        ``DELTA_BLOCK`` physics steps and rows are served from that block while the requested times fall on
        its grid; any other t (a new run, an irregular call) re-evaluates."""
        j = self._block_row(t, n)
        if j is None:
            self._dt0, j = t, 0
            times = t + self.h * np.arange(max(n, DELTA_BLOCK))
            self._dblock = np.stack([np.reshape(d(times), (-1, 3)) for d in self.disturbances])
        return self._dblock, j

    def _block_row(self, t: float, n: int) -> int | None:
        """The row of the evaluated block at time ``t`` if it holds the n physics steps from there, else None."""
        blk = self._dblock
        if blk is None:
            return None
        j = round((t - self._dt0) / self.h)
        if j < 0 or j + n > blk.shape[1] or abs(self._dt0 + j * self.h - t) > 1e-9:
            return None
        return j

    # --- the compiled chunk loop (kernels/twin.py) ------------------------------------------------------
    @property
    def compiled(self) -> bool:
        """Whether a compiled chunk loop may step this plant: one thread (a batch of one, or ``threads=1``, as
        the pools' workers run), no viewer. It steps each run's own ``MjData`` in turn; a batch on several
        threads stays on the Python loop and MuJoCo's thread pool."""
        return self.viewer is None and (self.batch_size == 1 or self.threads == 1)

    def kernel_span(self, t_grid, ka: int, kb: int, dt: float) -> int:
        """Get the disturbance block ready for control steps ``ka ..``: the step where the next call must
        start (at most ``kb``), the block then serving every physics step before it (as :meth:`step` would)."""
        n = round(dt / self.h)
        _, j0 = self._delta(float(t_grid[ka]), n)
        self._cursor[0] = j0
        k = ka + 1
        while k < kb and self._block_row(float(t_grid[k]), n) == j0 + (k - ka) * n:
            k += 1
        return k

    def kernel_args(self, dt: float, logged: tuple) -> tuple:
        """``args`` of the twin's kernels (kernels/twin.py) for control period ``dt`` after :meth:`kernel_span`:
        each run's ``MjData`` (made after a reset, its state the batch row's, then ``mj_forward`` as
        :meth:`reset` ends) loaded with the batch row's state; ``logged`` the kept runs' chunk buffers of
        :data:`KERNEL_SERIES`. :meth:`kernel_done` after the call puts the state back."""
        n = round(dt / self.h)
        if n < 1 or abs(n * self.h - dt) > 1e-9 * max(1.0, dt):
            raise ValueError(f"dt={dt} must be a positive multiple of the physics step {self.h}")
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        if self._mirror is None:
            datas = [mujoco.MjData(m) for m in self.models]
            for m, d, row in zip(self.models, datas, self.batch.state):
                mujoco.mj_setState(m, d, row, spec)
                mujoco.mj_forward(m, d)
            fields = ("qpos", "qvel", "ctrl", "xfrc_applied", "sensordata", "cvel", "subtree_com")
            addr = np.array([[m._address for m in self.models], [d._address for d in datas]]
                            + [[getattr(d, f).ctypes.data for d in datas] for f in fields], np.uint64)
            self._mirror = (datas, addr, self._dims.copy(), np.zeros(1))
        else:
            for m, d, row in zip(self.models, self._mirror[0], self.batch.state):
                mujoco.mj_setState(m, d, row, spec)
        datas, addr, dims, engine = self._mirror
        dims[_kt.D_NSTEP] = n
        mj = _kt.TwinView(addr=addr, dims=dims, wheel_dof=self._wheel_dof, roller_body=self._roller_body_flat,
                          wheel_qpos=self._wheel_qpos)
        return _kt.TwinArgs(mj=mj, theta=self._theta, delta=self._dblock, cursor=self._cursor, engine=engine,
                            logged=logged)

    def kernel_done(self) -> None:
        """After a compiled call: each run's state back into its batch row, the time inside ``mj_step`` added to
        :attr:`engine_time_s`."""
        datas, _, _, engine = self._mirror
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        for m, d, row in zip(self.models, datas, self.batch.state):
            mujoco.mj_getState(m, d, row, spec)
        self.engine_time_s += float(engine[0])
        engine[0] = 0.0

    def read_wheels(self, dargs, t: float) -> None:
        """A speed drive's wheel reading at ``t`` (the wheel joints' angles and speeds) into the driver's
        arrays (:func:`~mecanum_twin.plants.mujoco.kernels.read_wheels`)."""
        _kt.read_wheels(self._rows, dargs, float(t))

    def measure(self) -> np.ndarray:
        """(B, 3): x, y of the chassis origin and theta (unwrapped)."""
        out = np.empty((self.batch_size, 3))
        out[:, 0:2] = self._qpos[:, 0:2]
        out[:, 2] = self._theta
        return out

    def info(self) -> PlantInfo:
        qv, qp = self._qvel, self._qpos
        q_v = np.empty((self.batch_size, 3))
        q_v[:, 0:2] = qv[:, 0:2]                          # linear part of the free joint is already world frame
        q_v[:, 2] = _kt.yaw_rate(qp[:, 3], qp[:, 4], qp[:, 5], qp[:, 6], qv[:, 3], qv[:, 4], qv[:, 5])
        # slip and the chassis figures only if read (the loop reads them for the runs it keeps)
        return PlantInfo(q_v=q_v, wheel_speed=qv[:, self._wheel_dof], slip=self.contact_slip,
                         diagnostics=self._chassis_figures)

    def _chassis_figures(self) -> dict:
        return {"chassis_height": self.chassis_height()[:, None], "chassis_tilt": self.chassis_tilt()[:, None]}

    def contact_slip(self) -> np.ndarray:
        """(B, 4): per wheel, the tangential speed of the roller surface over the floor at its contact(s)
        [m/s], normal-force-weighted over that wheel's contacts; NaN if the wheel is off the floor. From the
        last physics step's forward pass, like the solver's constraint velocity ``J qvel``: each roller's
        contact sensor gives the contact point and normal force, the roller's spatial velocity ``cvel`` (about
        its tree's centre of mass, world axes) the material velocity there; the floor normal is +z. The
        compiled loop's own kernel (:func:`~mecanum_twin.plants.mujoco.kernels.contact_slip`) over the batch's rows."""
        out = np.empty((self.batch_size, 4))
        _kt.contact_slips(self._rows, out)
        return out

    def chassis_height(self) -> np.ndarray:
        """(B,): height of the chassis frame origin (the axle plane) above the floor [m]."""
        return self._qpos[:, 2].copy()

    def chassis_tilt(self) -> np.ndarray:
        """(B,): angle between the chassis z axis and the vertical [rad] (the z entry of :func:`_world_z_row`)."""
        return _kt.tilt_rows(self._qpos[:, 4], self._qpos[:, 5])

    def data(self, i: int = 0) -> mujoco.MjData:
        """Run i's state as a new ``MjData`` with its position-, velocity- and acceleration-dependent fields
        computed (``mj_forward``): for diagnostics and tests."""
        d = self.batch.get_data(i)
        mujoco.mj_forward(self.models[i], d)
        return d

    def set_payload(self, mass: np.ndarray, which: np.ndarray) -> None:
        """Payload mass ``mass[i]`` on the chassis of each run with ``which[i]``, effective from its next
        physics step. Its inertia is the chassis-footprint plate of ``Params.payload_J``. The contact impedance
        follows because the model computes the constraint-space diagonal exactly at run time
        (``diagexact``), not from compile-time masses."""
        mass, which = payload_rows(mass, which, self.batch_size)
        params = list(self.params)
        for i in np.flatnonzero(which):
            params[i] = params[i].replace(payload_mass=float(mass[i]))
            self.models[i].body_mass[self.payload_id] = mass[i]
            self.models[i].body_inertia[self.payload_id] = payload_inertia(params[i], float(mass[i]))
        self.params = tuple(params)
        self.batch.set_models(self.models)   # the batch reads its models again

    def close(self) -> None:
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None



def _open_viewer(model, data):
    """``mujoco.viewer.launch_passive`` where a display exists; a one-line error where none does."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RuntimeError("no display: --view needs a display (DISPLAY unset)")
    import mujoco.viewer  # noqa: PLC0415  (needs a GUI stack; only when asked)

    try:
        return mujoco.viewer.launch_passive(model, data)
    except Exception as exc:  # noqa: BLE001 - any GUI failure becomes one clear line
        raise RuntimeError(f"cannot open the MuJoCo viewer: {exc}") from exc
