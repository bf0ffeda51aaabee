"""The N-body active ladder, ``eq:N_harmonic_approx`` of the paper, in angle form.

    du_i/dt     = Pi n_i - (M u)_i
    dtheta_i/dt = n_perp_i . du_i/dt + sqrt(2 D) xi_i

with ``n = (cos theta, sin theta)``, ``n_perp = (-sin theta, cos theta)``, ``M`` the dynamical
matrix of :func:`hexbug_tracking.lattice.dynamical_matrix` and ``xi`` unit white noise. Model
units: time in gamma/k, length in l_a; the network's lengths are read as l_a.

Choices made here (documented once):

* **Schemes.** Euler-Maruyama (default, ``dt = 1e-2`` as in the paper) and stochastic Heun
  (predictor-corrector; the noise is additive in ``theta`` so Heun is consistent and of weak order 2
  in the drift, strong order 1). Both use one standard normal per node and step.
* **Stability.** Both schemes damp the stiffest elastic mode only if ``dt * omega_max^2 < 2``
  (Euler: amplification ``1 - h``; Heun: ``1 - h + h^2 / 2``, ``h = dt omega_max^2``). At the bound the
  stiffest mode neither grows nor decays (Euler flips its sign every step) which is not a
  simulation of overdamped dynamics, so the bound itself is refused: :class:`UnstableTimeStepError`
  when ``dt * omega_max^2 >= 2 (1 - 1e-9)`` (the margin absorbs the rounding of the eigenvalue).
* **Angles.** The numba engine keeps ``n`` as a unit vector turned by each step's angle increment
  (``|n| = 1`` to rounding, renormalised each step); ``theta = atan2(n_y, n_x)`` is wrapped to
  (-pi, pi] in the output.
* **Randomness.** Each run has a numpy ``Generator``; replicas and parameter sets get their own,
  ``np.random.SeedSequence(seed).spawn(R)``. The paper's initial state (``u = 0``, uniform random
  orientations) draws N uniforms from it unless ``theta0`` is given. The angular noise then comes
  from one SFC64 lane per node (:mod:`modelfit.model._noise`: numpy's ``SFC64``, bit for bit, and a
  ziggurat; both engines draw the same numbers), seeded from a ``SeedSequence`` of four words of the
  run's generator. ``D = 0`` draws no random numbers in the dynamics.
* **Extras** are built only when asked: ``nonlinear=True`` (geometric springs from the network's
  bonds and rest lengths instead of ``M``; central forces only: a network with bending terms is
  linear-response only and is refused), ``pinned=`` (nodes held at ``u = 0``; their polarity
  still diffuses).
* **Any network**: the linear path integrates ``-M u`` with ``M = dynamical_matrix(network)``, bending
  terms included (:mod:`hexbug_tracking.bending`); a measured structure is a network too
  (:func:`modelfit.fit.structure.measured_network`), so every structure goes through this one path.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from hexbug_tracking.engine import resolve_engine
from hexbug_tracking.errors import ParameterError, UnstableTimeStepError
from hexbug_tracking.io.metadata import Camera, Metadata, Structure
from hexbug_tracking.io.tracks import tracks_from_arrays, wrap_angle
from hexbug_tracking.lattice import ZERO_MODE_TOL, FloppyModeWarning, SpringNetwork, dynamical_matrix
from hexbug_tracking.progress import progress as progress_bar

from . import _kernels, _noise

__all__ = [
    "Trajectory",
    "simulate_ladder",
    "trajectory_to_tracks",
    "force_balance",
    "stability_bound",
    "DEFAULT_DT",
    "DEFAULT_SPACING_LA",
    "STABILITY_LIMIT",
]

#: Default time step (gamma/k), as in the paper.
DEFAULT_DT = 1e-2
#: Default lattice spacing of the model ladder, in l_a. The paper does not give it; 10 l_a keeps
#: the frozen-polarized bend (``u ~ Pi / omega_1^2 ~ 4 l_a`` at Pi / omega_1^2 = 4.17) well
#: inside a spacing, as for the Hexbug ladders (rings a few cm apart, bends of a few cm).
DEFAULT_SPACING_LA = 10.0
#: ``dt * omega_max^2`` must stay below this for both explicit schemes.
STABILITY_LIMIT = 2.0
_STABILITY_RTOL = 1e-9
_DENSE_EIG_MAX = 400
_INTEGRATORS = ("euler", "heun")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A simulated trajectory of the ladder, model units.

    Attributes
    ----------
    t : (T,) float array, gamma/k
        Sample times, ``t[0] = 0`` the initial state, then every ``save_every * dt``.
    u : (T, N, 2) or (R, T, N, 2) float array, l_a
        Displacements from the reference positions (R runs when replicas or parameter sets).
    theta : (T, N) or (R, T, N) float array, radians
        Polarity angles ``atan2(n_y, n_x)``, wrapped to (-pi, pi].
    params : dict
        ``pi``, ``noise`` (D), ``dt``, ``n_steps``, ``save_every``, ``integrator``, ``engine``, ``seed``,
        ``nonlinear``, ``pinned``, ``replicas``; with R runs ``pi`` and ``noise`` are (R,) lists.
    u_final : (2N,) or (R, 2N) float array, n_final : (N, 2) or (R, N, 2) float array
        The exact final state (``n`` the unit polarity vectors), to continue a run.

    Examples
    --------
    >>> from hexbug_tracking import Ladder
    >>> traj = simulate_ladder(Ladder(2, 12), pi=0.05, noise=1e-2, n_steps=100, save_every=10, seed=1, replicas=3)
    >>> traj.n_runs, traj.u.shape, traj.run(2).theta.shape
    (3, (3, 11, 24, 2), (11, 24))
    """

    t: np.ndarray
    u: np.ndarray
    theta: np.ndarray
    params: dict = field(default_factory=dict)
    u_final: np.ndarray | None = None
    n_final: np.ndarray | None = None

    @property
    def n_runs(self) -> int | None:
        """Number of runs R (leading axis), or None for a single trajectory."""
        return None if self.u.ndim == 3 else self.u.shape[0]

    def run(self, r: int) -> "Trajectory":
        """The r-th run of a multi-run trajectory as a single trajectory."""
        if self.n_runs is None:
            raise ParameterError("this trajectory holds a single run; there is no run axis to index")
        params = dict(self.params)
        params["pi"] = self.params["pi"][r]
        params["noise"] = self.params["noise"][r]
        params["run"] = int(r)
        return Trajectory(t=self.t, u=self.u[r], theta=self.theta[r], params=params,
                          u_final=None if self.u_final is None else self.u_final[r],
                          n_final=None if self.n_final is None else self.n_final[r])


def _extreme_eigenvalues(matrix: sp.spmatrix) -> tuple[float, float]:
    if matrix.shape[0] == 0:
        return 0.0, 0.0
    if matrix.shape[0] <= _DENSE_EIG_MAX:
        w = sla.eigvalsh(matrix.toarray())
        return float(w[0]), float(w[-1])
    v0 = np.cos(np.arange(matrix.shape[0]) * 0.7) + 1.5
    hi = spla.eigsh(matrix, k=1, which="LA", v0=v0, tol=1e-12, return_eigenvectors=False)[0]
    lo = spla.eigsh(matrix, k=1, sigma=-1e-3, which="LM", v0=v0, tol=1e-12, return_eigenvectors=False)[0]
    return float(lo), float(hi)


def _reduced_matrix(network: SpringNetwork, pinned) -> tuple[sp.csr_matrix, np.ndarray | None]:
    """M with the rows and columns of pinned nodes zeroed, and the mobile mask (None if no pins)."""
    matrix = dynamical_matrix(network)
    if pinned is None or len(pinned) == 0:
        return matrix, None
    mobile = np.ones(network.n_nodes, dtype=bool)
    mobile[pinned] = False
    keep = sp.diags(np.repeat(mobile.astype(float), 2))
    return (keep @ matrix @ keep).tocsr(), mobile


def stability_bound(network: SpringNetwork, *, pinned=None) -> float:
    """Largest stable time step ``2 / omega_max^2`` (gamma/k) of both explicit schemes (excluded).

    ``omega_max^2`` is the largest eigenvalue of the dynamical matrix (of its mobile part when nodes
    are pinned); for nonlinear springs it is the harmonic value at the reference state.

    Examples
    --------
    >>> from hexbug_tracking import Ladder
    >>> round(stability_bound(Ladder(2, 12)), 4)  # the default dt = 0.01 is far inside it
    0.5074
    """
    matrix, _ = _reduced_matrix(network, _check_pinned(network, pinned))
    return STABILITY_LIMIT / _extreme_eigenvalues(matrix)[1]


def _check_pinned(network, pinned):
    if pinned is None:
        return None
    arr = np.unique(np.asarray(pinned, dtype=np.int64).ravel())
    if arr.size and (arr.min() < 0 or arr.max() >= network.n_nodes):
        raise ParameterError(f"pinned nodes must be node indices in [0, {network.n_nodes}), got {arr.tolist()}")
    return arr


def _as_runs(pi, noise):
    pi_arr = np.atleast_1d(np.asarray(pi, dtype=float))
    noise_arr = np.atleast_1d(np.asarray(noise, dtype=float))
    try:
        pi_arr, noise_arr = np.broadcast_arrays(pi_arr, noise_arr)
    except ValueError:
        raise ParameterError(f"pi ({pi_arr.size} values) and noise ({noise_arr.size} values) must be scalars or "
                             "sequences of the same length") from None
    if pi_arr.ndim != 1 or pi_arr.size == 0:
        raise ParameterError("pi and noise must be scalars or 1-D sequences")
    if not np.all(np.isfinite(pi_arr)) or np.any(pi_arr < 0):
        raise ParameterError(f"pi (activity l_e / l_a) must be finite and >= 0, got {pi_arr.tolist()}")
    if not np.all(np.isfinite(noise_arr)) or np.any(noise_arr < 0):
        raise ParameterError(f"noise D must be finite and >= 0, got {noise_arr.tolist()}")
    return pi_arr.copy(), noise_arr.copy()


def _force_arrays(network: SpringNetwork, matrix: sp.csr_matrix, mobile, *, nonlinear: bool, dense: bool) -> dict:
    n = network.n_nodes
    forces = {
        "kind": _kernels.FORCE_NONLINEAR if nonlinear else _kernels.FORCE_HARMONIC,
        "mobile": np.ones(n, dtype=np.bool_) if mobile is None else mobile.astype(np.bool_),
        "has_pins": mobile is not None,
    }
    if nonlinear:
        forces.update(indptr=np.zeros(2 * n + 1, dtype=np.int64), indices=np.zeros(0, dtype=np.int64),
                      data=np.zeros(0))
        forces.update(bond_i=np.ascontiguousarray(network.bonds[:, 0]), bond_j=np.ascontiguousarray(network.bonds[:, 1]),
                      bond_k=np.ascontiguousarray(network.stiffness, dtype=float),
                      bond_l0=np.ascontiguousarray(network.rest_lengths, dtype=float),
                      ref=np.ascontiguousarray(np.vstack([network.positions, network.anchors])))
    else:
        m = matrix.tocsr()
        m.sort_indices()
        forces.update(indptr=m.indptr.astype(np.int64), indices=m.indices.astype(np.int64), data=m.data.astype(float))
        forces.update(bond_i=np.zeros(0, dtype=np.int64), bond_j=np.zeros(0, dtype=np.int64), bond_k=np.zeros(0),
                      bond_l0=np.zeros(0), ref=np.zeros((1, 2)))
        if dense:
            forces["dense"] = m.toarray()
    return forces


def _generators(seed, n_runs: int, single: bool):
    if isinstance(seed, np.random.Generator):
        return [seed] if single else list(seed.spawn(n_runs))
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    if single:
        return [np.random.default_rng(seq)]
    return [np.random.default_rng(s) for s in seq.spawn(n_runs)]


def _noise_seed(rng: np.random.Generator) -> np.random.SeedSequence:
    """The seed of a run's angular-noise lanes (:mod:`modelfit.model._noise`, one SFC64 lane per node):
    a SeedSequence of four words drawn from the run's generator, after its initial state."""
    return np.random.SeedSequence(rng.bit_generator.random_raw(4))


def _initial_state(network, rng, theta0, u0, r):
    n = network.n_nodes
    if theta0 is None:
        theta = rng.uniform(-np.pi, np.pi, size=n)
    else:
        theta = np.asarray(theta0, dtype=float)
        theta = theta[r] if theta.ndim == 2 else theta
        if theta.shape != (n,) or not np.all(np.isfinite(theta)):
            raise ParameterError(f"theta0 must be a finite (N,) = ({n},) array (or (R, N)), got shape {theta.shape}")
    if u0 is None:
        u = np.zeros(2 * n)
    else:
        u = np.asarray(u0, dtype=float)
        u = u[r] if u.ndim == 3 else u
        if u.size != 2 * n or not np.all(np.isfinite(u)):
            raise ParameterError(f"u0 must be a finite (N, 2) = ({n}, 2) array, l_a (or (R, N, 2))")
        u = u.reshape(2 * n).copy()
    return u, theta


def simulate_ladder(network: SpringNetwork, *, pi, noise, n_steps: int, dt: float = DEFAULT_DT, save_every: int = 1,
                    seed=None, integrator: str = "euler", theta0=None, u0=None, replicas: int | None = None,
                    engine: str = "auto", nonlinear: bool = False, pinned=None, progress: bool = False,
                    burn_in: int = 0) -> Trajectory:
    """Integrate ``eq:N_harmonic_approx`` on a spring network.

    Parameters
    ----------
    network : SpringNetwork
        The structure (e.g. :func:`hexbug_tracking.lattice.Ladder`); lengths in l_a.
    pi : float or (P,) floats
        Elasto-active coupling ``Pi = l_e / l_a`` (>= 0).
    noise : float or (P,) floats
        Angular noise ``D`` (>= 0, radians^2 per unit time). ``0`` draws no random numbers.
    n_steps : int
        Number of time steps; must be a multiple of ``save_every``.
    dt : float
        Time step, gamma/k (default 1e-2). Must satisfy ``dt * omega_max^2 < 2``.
    save_every : int
        Store every ``save_every``-th state (plus the initial one).
    seed : int, SeedSequence, Generator or None
        Seed of the run. With several runs, run ``r`` uses ``SeedSequence(seed).spawn(R)[r]``
        (``Generator.spawn`` for a Generator), and equals the single run with that seed to
        rounding (the runs of a call advance together, in a vectorised kernel). Same call, same
        trajectory, bit for bit.
    integrator : {"euler", "heun"}
        Euler-Maruyama or stochastic Heun.
    theta0 : (N,) or (R, N) array, radians, optional
        Initial orientations (default: uniform random, drawn from the run's generator).
    u0 : (N, 2) or (R, N, 2) array, l_a, optional
        Initial displacements (default 0).
    replicas : int, optional
        Runs per parameter set. With ``replicas`` or array-valued ``pi``/``noise`` the result has a
        leading run axis of length ``R = P * replicas`` (parameter-major: run ``p * replicas + j``).
    engine : {"auto", "numba", "numpy"}
        ``numba`` (sparse kernel; ``auto``) or the dense numpy reference.
    nonlinear : bool
        Geometric (finite-extension) spring forces from the bonds instead of ``-M u`` (central-force
        networks only: bending terms are linear-response, ``ParameterError``).
    pinned : sequence of int, optional
        Nodes held at ``u = 0``.
    progress : bool
        Show a progress bar.
    burn_in : int
        Steps integrated from the initial state before the first stored one (a start-up transient,
        not stored); the stored times then start at ``t[0] = burn_in * dt``.

    Returns
    -------
    Trajectory

    Raises
    ------
    UnstableTimeStepError
        ``dt * omega_max^2 >= 2``.
    ParameterError
        Non-physical ``pi``, ``noise``, ``dt``, bad shapes or options.

    Warns
    -----
    FloppyModeWarning
        The (mobile) network has zero modes: displacements along them are not bounded.

    Examples
    --------
    >>> from hexbug_tracking import Ladder
    >>> traj = simulate_ladder(Ladder(2, 12), pi=0.05, noise=1e-2, n_steps=1000, save_every=100, seed=1)
    >>> float(traj.t[-1]), traj.u.shape, traj.theta.shape
    (10.0, (11, 24, 2), (11, 24))
    """
    engine = resolve_engine(engine)
    if integrator not in _INTEGRATORS:
        raise ParameterError(f"integrator must be 'euler' or 'heun', got {integrator!r}")
    if not isinstance(network, SpringNetwork):
        raise ParameterError(f"network must be a SpringNetwork (e.g. Ladder(2, 12)), got {type(network).__name__}")
    if nonlinear and network.linear_response:
        raise ParameterError(f"{network.name or 'this network'} is a measured linear response, not springs in "
                             "equilibrium: simulate it with nonlinear=False")
    if nonlinear and network.has_bending:
        raise ParameterError(f"nonlinear=True integrates geometric central-force springs only; {network.name or 'this network'} "
                             f"has {len(network.angles)} bending terms, which are linear-response: use nonlinear=False")
    if not (np.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt must be a positive time step in units of gamma/k, got {dt}")
    n_steps, save_every = int(n_steps), int(save_every)
    if n_steps < 1 or save_every < 1:
        raise ParameterError(f"n_steps and save_every must be >= 1, got {n_steps} and {save_every}")
    if n_steps % save_every:
        raise ParameterError(f"n_steps ({n_steps}) must be a multiple of save_every ({save_every})")
    if replicas is not None and int(replicas) < 1:
        raise ParameterError(f"replicas must be >= 1, got {replicas}")
    burn_in = int(burn_in)
    if burn_in < 0:
        raise ParameterError(f"burn_in must be >= 0 steps, got {burn_in}")
    pi_arr, noise_arr = _as_runs(pi, noise)
    single = replicas is None and np.ndim(pi) == 0 and np.ndim(noise) == 0
    n_rep = 1 if replicas is None else int(replicas)
    pi_runs, noise_runs = np.repeat(pi_arr, n_rep), np.repeat(noise_arr, n_rep)
    n_runs = len(pi_runs)
    pinned = _check_pinned(network, pinned)
    matrix, mobile = _reduced_matrix(network, pinned)
    lam_min, lam_max = _extreme_eigenvalues(matrix)
    if dt * lam_max >= STABILITY_LIMIT * (1 - _STABILITY_RTOL):
        raise UnstableTimeStepError(
            f"dt = {dt:g} violates the stability bound dt * omega_max^2 < 2 (omega_max^2 = {lam_max:.6g}, "
            f"dt * omega_max^2 = {dt * lam_max:.6g}); use dt < {STABILITY_LIMIT / lam_max:.6g}")
    n_zero = _count_zero_modes(matrix, mobile, lam_min)
    if n_zero:
        warnings.warn(f"the simulated network has {n_zero} zero (floppy) mode(s): displacements along them are "
                      "not bounded (use prestretch > 1 or pin nodes)", FloppyModeWarning, stacklevel=2)
    forces = _force_arrays(network, matrix, mobile, nonlinear=nonlinear, dense=engine == "numpy")
    rngs = _generators(seed, n_runs, single)
    n = network.n_nodes
    n_frames = n_steps // save_every + 1
    out_u = np.empty((n_runs, n_frames, n, 2))
    out_theta = np.empty((n_runs, n_frames, n))
    u = np.empty((n_runs, 2 * n))
    theta = np.empty((n_runs, n))
    seeds = {}
    for r in range(n_runs):
        u[r], theta[r] = _initial_state(network, rngs[r], theta0, u0, r)
        if noise_runs[r] > 0:
            seeds[r] = _noise_seed(rngs[r])
    lanes = np.zeros((n_runs, 4, n), dtype=np.uint64)
    lanes[list(seeds)] = _noise.seed_lanes(seeds.values(), n)
    out_u[:, 0] = u.reshape(n_runs, n, 2)
    out_theta[:, 0] = wrap_angle(theta)
    sigma = np.sqrt(2.0 * noise_runs * dt)
    state = np.stack([np.cos(theta), np.sin(theta)], axis=-1) if engine == "numba" else theta.copy()
    run = _kernels.run_numba if engine == "numba" else _kernels.run_numpy
    kw = dict(dt=dt, pi=pi_runs, sigma=sigma, lanes=lanes, heun=integrator == "heun", forces=forces)
    chunk_frames = max(1, (n_frames - 1) // 100) if progress else n_frames - 1
    bar = None
    if progress:
        bar = progress_bar(total=n_runs * (burn_in + n_steps), desc="simulate", unit="step", unit_scale=True)
    try:
        if burn_in:  # the transient: one save at its end, into a scratch pair of frames
            scratch_u, scratch_theta = np.empty((n_runs, 2, n, 2)), np.empty((n_runs, 2, n))
            run(u, state, burn_in, burn_in, scratch_u, scratch_theta, 0, **kw)
            out_u[:, 0], out_theta[:, 0] = scratch_u[:, 1], scratch_theta[:, 1]
            if bar is not None:
                bar.update(n_runs * burn_in)
        done = 0
        while done < n_frames - 1:  # all runs together, in chunks of frames for the progress bar
            frames = min(chunk_frames, n_frames - 1 - done)
            run(u, state, frames * save_every, save_every, out_u, out_theta, done, **kw)
            done += frames
            if bar is not None:
                bar.update(n_runs * frames * save_every)
    finally:
        if bar is not None:
            bar.close()
    u_final = u
    n_final = state if engine == "numba" else np.stack([np.cos(state), np.sin(state)], axis=-1)
    t = (np.arange(n_frames) + burn_in / save_every) * (save_every * dt)
    params = {"pi": pi_runs.tolist(), "noise": noise_runs.tolist(), "dt": float(dt), "n_steps": n_steps,
              "burn_in": burn_in,
              "save_every": save_every, "integrator": integrator, "engine": engine,
              "seed": seed if isinstance(seed, (int, type(None))) else repr(seed), "nonlinear": bool(nonlinear),
              "pinned": None if pinned is None else pinned.tolist(), "replicas": replicas,
              "omega_max2": lam_max}
    if single:
        params["pi"], params["noise"] = float(pi_runs[0]), float(noise_runs[0])
        return Trajectory(t=t, u=out_u[0], theta=out_theta[0], params=params, u_final=u_final[0], n_final=n_final[0])
    return Trajectory(t=t, u=out_u, theta=out_theta, params=params, u_final=u_final, n_final=n_final)


def _count_zero_modes(matrix, mobile, lam_min):
    if lam_min >= ZERO_MODE_TOL:
        return 0
    n_pinned_dof = 0 if mobile is None else 2 * int(np.sum(~mobile))
    if matrix.shape[0] <= _DENSE_EIG_MAX:
        w = sla.eigvalsh(matrix.toarray())
        return int(np.sum(np.abs(w) < ZERO_MODE_TOL)) - n_pinned_dof
    return 1


def force_balance(network: SpringNetwork, theta, *, pi: float) -> np.ndarray:
    """Displacements of the frozen (D = 0) state with orientations ``theta``: ``u* = Pi M^-1 n``.

    Parameters
    ----------
    network : SpringNetwork
    theta : (N,) float array, radians
    pi : float
        Activity Pi.

    Returns
    -------
    (N, 2) float array, l_a

    Raises
    ------
    ParameterError
        When ``M`` has zero (floppy) modes: there is no unique force-balanced state.

    Examples
    --------
    >>> import numpy as np
    >>> from hexbug_tracking import Ladder
    >>> u = force_balance(Ladder(2, 12), np.full(24, np.pi / 2), pi=0.05)  # every Hexbug pushes across
    >>> u.shape, round(float(u[:, 1].max()), 3), bool(abs(u[:, 0]).max() < 1e-12)
    ((24, 2), 4.8, True)
    """
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (network.n_nodes,):
        raise ParameterError(f"theta must be an (N,) = ({network.n_nodes},) array, got shape {theta.shape}")
    matrix = dynamical_matrix(network)
    lam_min, _ = _extreme_eigenvalues(matrix)
    if lam_min < ZERO_MODE_TOL:
        raise ParameterError(f"the dynamical matrix has zero (floppy) modes (smallest eigenvalue {lam_min:.3g}): "
                             "force balance u = Pi M^-1 n has no unique solution; use prestretch > 1")
    n = np.column_stack([np.cos(theta), np.sin(theta)]).ravel()
    return (float(pi) * spla.spsolve(matrix.tocsc(), n)).reshape(-1, 2)


def trajectory_to_tracks(traj: Trajectory, network: SpringNetwork, *, px_per_la: float | None = None,
                         run: int | None = None) -> pd.DataFrame:
    """A trajectory as a tracks table (docs/architecture.md) that ``hexbug analyze`` reads.

    Parameters
    ----------
    traj : Trajectory
        A single run, or a multi-run trajectory with ``run`` given.
    network : SpringNetwork
        The simulated structure (reference positions; any network: one that is not a W x L lattice
        is one row of N nodes, and the metadata's structure names it).
    px_per_la : float, optional
        Camera scale. Default: model units (``x, y`` in l_a, metadata ``units = "model"``); when
        given, ``x, y`` and the reference positions are in pixels (``units = "px"``). Time stays in
        model units (gamma/k) either way.
    run : int, optional
        Which run of a multi-run trajectory.

    Returns
    -------
    DataFrame
        Columns frame, time, node, row, col, x, y, theta; its metadata: units ``"model"`` (or
        ``"px"``), time unit ``"model"``, ``fps`` (frames per model time unit), the structure
        (W, L, prestretch, and the network itself when it is not the ideal ladder), producer
        ``"hexbug simulate"``, the camera (exposure 0: instantaneous
        samples; ``px_per_la``), the exact ``reference_positions`` and the simulation parameters.

    Examples
    --------
    >>> from hexbug_tracking import Ladder, tracks_metadata
    >>> ladder = Ladder(2, 12)
    >>> traj = simulate_ladder(ladder, pi=0.05, noise=1e-2, n_steps=100, save_every=10, seed=1)
    >>> table = trajectory_to_tracks(traj, ladder)
    >>> len(table), tracks_metadata(table).fps
    (264, 10.0)
    """
    if traj.n_runs is not None:
        if run is None:
            raise ParameterError(f"the trajectory holds {traj.n_runs} runs; say which with run=")
        traj = traj.run(run)
    n = traj.theta.shape[1]
    if n != network.n_nodes:
        raise ParameterError(f"the trajectory has {n} nodes but the network {network.n_nodes}")
    scale = 1.0 if px_per_la is None else float(px_per_la)
    if not (np.isfinite(scale) and scale > 0):
        raise ParameterError(f"px_per_la must be positive, got {px_per_la}")
    ref = np.asarray(network.positions) * scale
    meta = Metadata(structure=Structure.from_network(network),
                    fps=1.0 / (traj.params["dt"] * traj.params["save_every"]),
                    units="model" if px_per_la is None else "px", time_unit="model", source="simulation",
                    producer="hexbug simulate", camera=Camera(exposure=0.0, px_per_la=px_per_la),
                    reference_positions=ref, parameters={**traj.params, "spacing_la": network.spacing})
    return tracks_from_arrays(ref[None] + traj.u * scale, traj.theta, meta, time=traj.t)
