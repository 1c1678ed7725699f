"""Multi-process :class:`ParallelEnvVecEnv`: env copies stepped in ``n_workers`` processes.

:class:`SubprocParallelVecEnv` has the slot layout, spaces, seeding semantics, SB3 episode-end
semantics and mixed-team hook of :class:`~formation_marl.train.vec_env.ParallelEnvVecEnv`
(read its module docstring), and gives the *same* results: for the same ``env_fn``,
``n_envs``, ``controlled_agents``, ``fixed_policy_fn`` and seed, every observation, reward,
done flag and info (``terminal_observation`` included) is bit-identical to one in-process
``ParallelEnvVecEnv`` over all copies, whatever ``n_workers`` is. Training with PPO is thus
reproducible across worker counts (it does not speed up the env physics, which is the same
code: it runs the copies on several cores).

Design: the ``n_envs`` copies are split into ``n_workers`` contiguous blocks (the first
``n_envs % n_workers`` workers get one copy more). Worker ``k`` holding copies
``[c_k, c_k + m_k)`` runs its own in-process ``ParallelEnvVecEnv`` over those ``m_k`` copies and
steps them in a loop, so one vector step costs one pipe round trip per worker (actions in;
observations, rewards, dones, infos out), not one per copy. Seeding ``seed(s)`` seeds worker
``k`` with ``s + c_k``, so its local copy ``j`` resets with ``s + c_k + j`` and draws later
episode seeds from the generator of global copy ``c_k + j``: exactly the in-process streams.
Messages are pickled over :func:`multiprocessing.Pipe` (the per-step infos have to be pickled
anyway; the observations are small next to them).

Cost: each worker pays its copies' env steps plus pickling their infos, the main process a
pipe round trip and unpickling; on 2 cores that overhead makes 2 workers break even at best
(measurements in docs/benchmarks.md, "Multi-process stepping").

Processes start with the ``"forkserver"`` method (``"spawn"`` where it is unavailable or when
asked); ``"fork"`` is refused, since forking a process that runs torch threads can deadlock.
Consequence: ``env_fn`` and ``fixed_policy_fn`` are pickled into the workers, so they must be
picklable -- module-level functions, classes, or :func:`functools.partial` of them, not
lambdas or closures (e.g. ``functools.partial(make_policy, "expert")`` as the mixed-team
factory; :func:`formation_marl.train.ppo.make_env_fn` returns such a partial). An unpicklable
one raises :class:`TypeError` naming the argument. As with any non-fork multiprocessing, a
script that builds this VecEnv must guard its entry point with ``if __name__ == "__main__":``.
Each worker sets ``torch.set_num_threads(1)`` (a fixed PPO teammate must not oversubscribe the
cores). The fork server is asked to preload this module (so it imports numpy / torch / SB3
once, running no torch op, instead of every worker importing them for seconds): the first
construction in a process pays that import, later ones start in a fraction of a second.

Errors: an exception raised by the env or fixed policy inside a worker during ``reset`` /
``step`` / ``seed`` / ``states`` / ``get_images`` raises :class:`SubprocWorkerError` (naming the
worker, its env copies and the command, with the worker's traceback; ``__cause__`` is the
original exception when it can be pickled). Errors of the attribute API (``get_attr``,
``set_attr``, ``env_method``, ``env_is_wrapped``) and of the construction of the copies are
re-raised with their original type (SB3 relies on ``AttributeError`` from ``get_attr``), with
the worker's traceback as a note. A worker process that dies (killed, segfault) is detected
while waiting for it (no hang) and raises :class:`SubprocWorkerError`; after a worker error the
VecEnv is unusable except for :meth:`SubprocParallelVecEnv.close`, which stops every worker
(terminating one that does not exit within a timeout).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import sys
import traceback
import weakref
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from formation_marl.train.vec_env import ParallelEnvVecEnv, SlotVecEnv, envelope

__all__ = ["SubprocParallelVecEnv", "SubprocWorkerError", "split_copies"]

_POLL_S = 0.2        # how often a waiting parent checks that the worker is still alive
_CLOSE_TIMEOUT_S = 5.0


class SubprocWorkerError(RuntimeError):
    """A worker process raised while stepping / resetting its env copies, or died."""


class _RemoteTraceback(Exception):
    """Carrier of a worker's formatted traceback (shown as the cause chain's text)."""

    def __str__(self) -> str:
        return self.args[0]


def split_copies(n_envs: int, n_workers: int) -> list[tuple[int, int]]:
    """Contiguous ``(first_copy, n_copies)`` blocks of ``n_envs`` copies over ``n_workers``.

    The first ``n_envs % n_workers`` workers get one copy more, e.g. 5 copies over 2 workers
    -> ``[(0, 3), (3, 2)]``.
    """
    base, extra = divmod(n_envs, n_workers)
    blocks, first = [], 0
    for k in range(n_workers):
        m = base + (1 if k < extra else 0)
        blocks.append((first, m))
        first += m
    return blocks


def _pack_exception(exc: BaseException) -> tuple[Any, str, str, str]:
    """``(exception or None if unpicklable, type name, message, formatted traceback)``."""
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    try:
        pickle.loads(pickle.dumps(exc))
        payload = exc
    except Exception:  # noqa: BLE001 - anything unpicklable is sent as text only
        payload = None
    return payload, type(exc).__name__, str(exc), tb


def _worker(conn, env_fn, fixed_policy_fn, n_copies: int, controlled_agents) -> None:
    """Worker loop: an in-process ParallelEnvVecEnv over this worker's copies."""
    if "torch" in sys.modules:  # a fixed PPO teammate must not oversubscribe the cores
        sys.modules["torch"].set_num_threads(1)
    try:
        try:
            venv = ParallelEnvVecEnv(env_fn, n_copies, controlled_agents=controlled_agents,
                                     fixed_policy_fn=fixed_policy_fn)
        except Exception as exc:  # noqa: BLE001 - reported to the parent
            conn.send(("error", _pack_exception(exc)))
            return
        conn.send(("ok", {
            "observation_space": venv.observation_space, "action_space": venv.action_space,
            "possible_agents": venv.possible_agents, "agents": venv.agents,
            "fixed_agents": venv.fixed_agents}))
        while True:
            try:
                cmd, payload = conn.recv()
            except (EOFError, OSError):   # parent gone
                break
            if cmd == "close":
                venv.close()
                conn.send(("ok", None))
                break
            try:
                result = _run_command(venv, cmd, payload)
            except Exception as exc:  # noqa: BLE001 - reported to the parent
                conn.send(("error", _pack_exception(exc)))
            else:
                conn.send(("ok", result))
    except KeyboardInterrupt:   # Ctrl-C reaches the whole process group; the parent reports
        pass
    finally:
        conn.close()


def _run_command(venv: ParallelEnvVecEnv, cmd: str, payload: Any) -> Any:
    if cmd == "step":
        venv.step_async(payload)
        obs, rew, done, infos = venv.step_wait()
        return obs, rew, done, infos, (list(venv.reset_infos) if done.any() else None)
    if cmd == "reset":
        venv.set_options(payload)
        obs = venv.reset()
        return obs, list(venv.reset_infos)
    if cmd == "seed":
        return venv.seed(payload)
    if cmd == "get_attr":
        name, slots = payload
        return venv.get_attr(name, slots)
    if cmd == "set_attr":
        name, value, slots = payload
        return venv.set_attr(name, value, slots)
    if cmd == "env_method":
        name, args, kwargs, slots = payload
        return venv.env_method(name, *args, indices=slots, **kwargs)
    if cmd == "env_is_wrapped":
        wrapper, slots = payload
        return venv.env_is_wrapped(wrapper, slots)
    if cmd == "get_images":
        return list(venv.get_images())
    if cmd == "states":
        return venv.states()
    raise ValueError(f"unknown worker command {cmd!r}")


def _preload_forkserver(ctx) -> None:
    """Have the fork server import this module (numpy, torch, SB3) once, before it forks.

    Otherwise every worker re-imports SB3 and torch (seconds each). The server only imports
    them (no torch op runs there), so its forks stay safe. No effect once the server runs.
    """
    from multiprocessing import forkserver

    server = getattr(forkserver, "_forkserver", None)
    current = list(getattr(server, "_preload_modules", None) or ["__main__"])
    if __name__ not in current:
        ctx.set_forkserver_preload([*current, __name__])
    # Start the server now, from the directory holding the formation_marl package this process
    # imported: the server runs ``python -c ...``, which puts its current directory first on
    # sys.path (Python <= 3.12 ignores the sys_path it is given), so from any other directory
    # holding a formation_marl/ folder (a source checkout) the workers would run that copy of
    # the code instead of this process's. Workers still run in the caller's directory
    # (multiprocessing chdirs each child to it).
    import formation_marl

    home = os.path.dirname(os.path.dirname(os.path.abspath(formation_marl.__file__)))
    cwd = os.getcwd()
    os.chdir(home)
    try:
        forkserver.ensure_running()
    finally:
        os.chdir(cwd)


def _stop_workers(conns: list, procs: list, pending: bool) -> None:
    """Ask every worker to close, wait for it, terminate it if it does not exit in time."""
    for conn, proc in zip(conns, procs, strict=True):
        try:
            if pending and proc.is_alive() and conn.poll(_CLOSE_TIMEOUT_S):
                conn.recv()   # the pending step's reply
            if proc.is_alive():
                conn.send(("close", None))
        except (BrokenPipeError, EOFError, OSError):
            pass
    for conn, proc in zip(conns, procs, strict=True):
        try:
            if proc.is_alive() and conn.poll(_CLOSE_TIMEOUT_S):
                conn.recv()
        except (EOFError, OSError):
            pass
        proc.join(timeout=_CLOSE_TIMEOUT_S)
        if proc.is_alive():
            proc.terminate()
            proc.join(timeout=_CLOSE_TIMEOUT_S)
        conn.close()


def _check_picklable(name: str, obj: Any) -> None:
    try:
        pickle.dumps(obj)
    except Exception as exc:  # noqa: BLE001 - pickling raises many types
        raise TypeError(
            f"{name}: {obj!r} is not picklable ({type(exc).__name__}: {exc}); "
            "SubprocParallelVecEnv pickles it into its worker processes, so use a module-level "
            "function or class, or functools.partial of one, not a lambda or closure "
            "(or use ParallelEnvVecEnv / n_workers=1)") from None


class SubprocParallelVecEnv(SlotVecEnv):
    """``n_envs`` PettingZoo ParallelEnv copies in ``n_workers`` processes, one slot per agent.

    Same slots, spaces, seeding and results as
    ``ParallelEnvVecEnv(env_fn, n_envs, controlled_agents=..., fixed_policy_fn=...)``
    (see the module docstring); ``env_fn`` and ``fixed_policy_fn`` must be picklable.

    :param env_fn: picklable factory of a fresh ``ParallelEnv``, called once per copy in the
        worker that holds it.
    :param n_envs: number of env copies (>= 1). ``num_envs = n_envs * len(controlled_agents)``.
    :param n_workers: worker processes, ``1 <= n_workers <= n_envs``; copies are split in
        contiguous blocks (:func:`split_copies`).
    :param controlled_agents: learner agents that get slots (default all ``possible_agents``).
    :param fixed_policy_fn: picklable ``fixed_policy_fn(env_copy, fixed_agents) -> policy``
        driving the other agents, called once per copy inside the worker.
    :param start_method: ``"forkserver"`` (default where available) or ``"spawn"``.
    """

    def __init__(
        self,
        env_fn: Callable[[], Any],
        n_envs: int = 1,
        n_workers: int = 2,
        *,
        controlled_agents: Sequence[str] | None = None,
        fixed_policy_fn: Callable[[Any, list[str]], Any] | None = None,
        start_method: str | None = None,
    ):
        if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs: {n_envs!r} must be an integer >= 1")
        if (isinstance(n_workers, bool) or not isinstance(n_workers, int)
                or not 1 <= n_workers <= n_envs):
            raise ValueError(f"n_workers: {n_workers!r} must be an integer in [1, n_envs = "
                             f"{n_envs}] (each worker holds at least one env copy)")
        methods = mp.get_all_start_methods()
        if start_method is None:
            start_method = "forkserver" if "forkserver" in methods else "spawn"
        if start_method not in ("forkserver", "spawn") or start_method not in methods:
            allowed = [m for m in ("forkserver", "spawn") if m in methods]
            raise ValueError(f"start_method: {start_method!r} must be one of {allowed} (fork "
                             "is unsafe in a process running torch threads)")
        _check_picklable("env_fn", env_fn)
        if fixed_policy_fn is not None:
            _check_picklable("fixed_policy_fn", fixed_policy_fn)
        controlled = None if controlled_agents is None else list(controlled_agents)

        self.n_workers = n_workers
        self.start_method = start_method
        self.blocks = split_copies(n_envs, n_workers)
        self._closed = False
        self._broken: str | None = None
        self._waiting = False
        ctx = mp.get_context(start_method)
        if start_method == "forkserver":
            _preload_forkserver(ctx)
        self._conns: list[Any] = []
        self._procs: list[Any] = []
        # stops the workers if close() is never called (collection or interpreter exit)
        self._finalizer = weakref.finalize(self, _stop_workers, self._conns, self._procs, False)
        try:
            for k, (_first, m) in enumerate(self.blocks):
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_worker, args=(child, env_fn, fixed_policy_fn, m,
                                                         controlled),
                                   daemon=True, name=f"SubprocParallelVecEnv-worker-{k}")
                proc.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(proc)
            metas = self._gather(range(n_workers), "init", reraise=True)
        except BaseException:
            self.close()
            raise

        meta = metas[0]
        for k, other in enumerate(metas[1:], start=1):
            for key in ("possible_agents", "agents", "fixed_agents", "action_space"):
                if other[key] != meta[key]:
                    self.close()
                    raise ValueError(f"worker {k} built env copies with {key} {other[key]}, "
                                     f"worker 0 has {meta[key]}; env_fn must build identical "
                                     "envs")
        self.possible_agents: list[str] = list(meta["possible_agents"])
        self.fixed_agents: list[str] = list(meta["fixed_agents"])
        # slot range [lo, hi) of each worker (VecEnv.__init__ already asks the workers)
        n_agents = len(meta["agents"])
        self._slot_ranges = [(first * n_agents, (first + m) * n_agents)
                             for first, m in self.blocks]
        self._slot_worker = np.repeat(np.arange(n_workers),
                                      [m * n_agents for _, m in self.blocks])
        self._init_slots(n_envs, meta["agents"],
                         envelope([m["observation_space"] for m in metas]), meta["action_space"])

    # ----------------------------------------------------------------- worker messaging
    def _worker_text(self, k: int) -> str:
        first, m = self.blocks[k]
        copies = f"copy {first}" if m == 1 else f"copies {first}-{first + m - 1}"
        return f"worker {k} (env {copies})"

    def _check_usable(self) -> None:
        if self._closed:
            raise RuntimeError("SubprocParallelVecEnv is closed")
        if self._broken is not None:
            raise SubprocWorkerError(f"SubprocParallelVecEnv is unusable after an earlier worker "
                                     f"error ({self._broken}); close() it")

    def _send(self, k: int, cmd: str, payload: Any = None) -> None:
        try:
            self._conns[k].send((cmd, payload))
        except (BrokenPipeError, EOFError, OSError) as exc:
            self._broken = f"{self._worker_text(k)} is gone"
            raise SubprocWorkerError(
                f"{self._worker_text(k)} cannot receive {cmd!r}: the process has exited "
                f"(exit code {self._procs[k].exitcode}); close() this VecEnv") from exc

    def _recv(self, k: int, cmd: str) -> tuple[str, Any]:
        conn, proc = self._conns[k], self._procs[k]
        try:
            while not conn.poll(_POLL_S):
                if not proc.is_alive():
                    break
            return conn.recv()
        except (EOFError, OSError, ConnectionError):
            proc.join(timeout=1.0)
            self._broken = f"{self._worker_text(k)} died"
            hint = ("; if it died at start-up, env_fn / fixed_policy_fn may not be importable in "
                    "a fresh process (define them in an importable module; the worker's stderr "
                    "shows its traceback)" if cmd == "init" else "")
            raise SubprocWorkerError(
                f"{self._worker_text(k)} died during {cmd!r} (exit code {proc.exitcode}); "
                f"close() this VecEnv{hint}") from None

    def _gather(self, workers, cmd: str, *, reraise: bool = False) -> list[Any]:
        """Receive one reply from each of ``workers`` (all of them, even after an error)."""
        results, error = [], None
        for k in workers:
            try:
                status, value = self._recv(k, cmd)
            except SubprocWorkerError as exc:
                error = error or exc
                continue
            if status == "ok":
                results.append(value)
            elif error is None:
                error = self._worker_exception(k, cmd, value, reraise)
        if error is not None:
            if not reraise:
                self._broken = str(error).splitlines()[0]
            raise error
        return results

    def _worker_exception(self, k: int, cmd: str, packed, reraise: bool) -> BaseException:
        exc, type_name, message, tb = packed
        where = f"{self._worker_text(k)} raised {type_name} during {cmd!r}"
        if reraise and exc is not None:
            exc.__cause__ = _RemoteTraceback(f"{where}; worker traceback:\n{tb}")
            return exc
        error = SubprocWorkerError(f"{where}: {message}\n--- worker traceback ---\n{tb}")
        error.__cause__ = exc if exc is not None else _RemoteTraceback(tb)
        return error

    def _call(self, cmd: str, payloads: dict[int, Any], *, reraise: bool = False) -> dict:
        """Send ``payloads[k]`` to each worker ``k``, then gather their replies (in parallel)."""
        self._check_usable()
        for k, payload in payloads.items():
            self._send(k, cmd, payload)
        return dict(zip(payloads, self._gather(payloads, cmd, reraise=reraise), strict=True))

    # ----------------------------------------------------------------- slot mapping
    def worker_of_slot(self, slot: int) -> int:
        """Index of the worker process holding VecEnv slot ``slot``."""
        return int(self._slot_worker[slot])

    # ----------------------------------------------------------------- seeding
    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed the next reset: copy ``i`` resets with ``seed + i``; returns per-slot seeds.

        As :meth:`ParallelEnvVecEnv.seed` (worker ``k`` whose first copy is ``c_k`` is seeded
        with ``seed + c_k``). ``seed=None`` draws a random base seed.
        """
        seed = self._base_seed(seed)
        replies = self._call("seed", {k: seed + first for k, (first, _) in
                                      enumerate(self.blocks)})
        self._seeds = [s for k in range(self.n_workers) for s in replies[k]]
        return list(self._seeds)

    # ----------------------------------------------------------------- reset / step
    def reset(self) -> VecEnvObs:
        """Reset every copy (using pending seeds / options once) and return stacked obs."""
        replies = self._call("reset", {k: self._options[lo:hi]
                                       for k, (lo, hi) in enumerate(self._slot_ranges)})
        obs = []
        for k, (lo, hi) in enumerate(self._slot_ranges):
            worker_obs, reset_infos = replies[k]
            obs.append(worker_obs)
            self.reset_infos[lo:hi] = reset_infos
        self._reset_seeds()
        self._reset_options()
        return np.concatenate(obs)

    def step_async(self, actions: np.ndarray) -> None:
        """Send each worker its block of actions, shape ``(num_envs, *action_shape)``."""
        self._check_usable()
        if self._waiting:
            raise RuntimeError("step_async called twice without step_wait")
        actions = self._checked_actions(actions)
        for k, (lo, hi) in enumerate(self._slot_ranges):
            self._send(k, "step", actions[lo:hi])
        self._waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        """Gather every worker's step (auto-reset of ended copies happens in the workers)."""
        if not self._waiting:
            raise RuntimeError("step_wait called without step_async")
        self._waiting = False
        replies = self._gather(range(self.n_workers), "step")
        obs, rew, done, infos = [], [], [], []
        for (lo, hi), (w_obs, w_rew, w_done, w_infos, w_reset_infos) in zip(
                self._slot_ranges, replies, strict=True):
            obs.append(w_obs)
            rew.append(w_rew)
            done.append(w_done)
            infos.extend(w_infos)
            if w_reset_infos is not None:
                self.reset_infos[lo:hi] = w_reset_infos
        return np.concatenate(obs), np.concatenate(rew), np.concatenate(done), infos

    # ----------------------------------------------------------------- misc VecEnv API
    def close(self) -> None:
        """Stop every worker (closing its env copies); terminate any that does not exit.

        Also runs when the VecEnv is garbage-collected or at interpreter exit.
        """
        if self._closed:
            return
        self._closed = True
        self._finalizer.detach()
        _stop_workers(self._conns, self._procs, self._waiting)
        self._waiting = False

    def states(self) -> np.ndarray:
        """Global ``env.state()`` of every copy, stacked in copy order."""
        replies = self._call("states", dict.fromkeys(range(self.n_workers)))
        return np.concatenate([replies[k] for k in range(self.n_workers)])

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One ``rgb_array`` frame per env copy (not per slot), in copy order."""
        replies = self._call("get_images", dict.fromkeys(range(self.n_workers)))
        return [img for k in range(self.n_workers) for img in replies[k]]

    def _route(self, indices: VecEnvIndices) -> tuple[list[int], dict[int, list[int]]]:
        """Worker of each requested slot and, per worker, its local slots (request order)."""
        slots = [int(s) for s in self._get_indices(indices)]
        for s in slots:
            if not -self.num_envs <= s < self.num_envs:
                raise IndexError(f"indices: slot {s} out of range [0, {self.num_envs})")
        slots = [s % self.num_envs for s in slots]
        workers = [self.worker_of_slot(s) for s in slots]
        local: dict[int, list[int]] = {}
        for s, k in zip(slots, workers, strict=True):
            local.setdefault(k, []).append(s - self._slot_ranges[k][0])
        return workers, local

    def _per_slot(self, cmd: str, make_payload, indices: VecEnvIndices) -> list[Any]:
        workers, local = self._route(indices)
        if not local:
            return []
        replies = self._call(cmd, {k: make_payload(slots) for k, slots in local.items()},
                             reraise=True)
        iters = {k: iter(replies[k]) for k in replies}
        return [next(iters[k]) for k in workers]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute of the env copy behind each requested slot (values are pickled)."""
        return self._per_slot("get_attr", lambda slots: (attr_name, slots), indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute on the env copies behind the requested slots (shared by agents)."""
        _, local = self._route(indices)
        if local:
            self._call("set_attr", {k: (attr_name, value, slots) for k, slots in local.items()},
                       reraise=True)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        """Call a method once per distinct env copy; the result is repeated for each slot."""
        return self._per_slot(
            "env_method", lambda slots: (method_name, method_args, method_kwargs, slots),
            indices)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        """Whether the env copy behind each slot has ``wrapper_class`` in its ``.env`` chain."""
        return self._per_slot("env_is_wrapped", lambda slots: (wrapper_class, slots), indices)
