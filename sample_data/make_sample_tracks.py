"""Make ``sample_tracks.parquet``: a small synthetic tracks table with a known truth.

Run from anywhere: ``python sample_data/make_sample_tracks.py`` (seeded: the same file every time).
A simulator-made recording will replace it in ``hexbug demo`` later.

Truth (also stored in the file's metadata under ``parameters``):

- ladder: W = 2 rows x L = 12 columns (N = 24), ``Ladder(2, 12, prestretch=1.28)``, whose lowest
  mode (index 1) is the first in-phase transverse mode ``phi_1`` (omega_1^2 = 0.012713);
- camera: lattice spacing 60 px, ladder rotated by ROTATION_DEG = 4 degrees (e_par at +4 degrees
  from the image x axis, image convention y down), node (0, 0) at ORIGIN_PX = (150, 200) px;
  20 frames per second, 1000 frames (50 s);
- polarities: in the lattice frame, ``n_i(t) ∝ (s xi_par, c(t) g_i + s xi_perp)`` with
  ``c(t) = cos(2 pi f t)``, f = F_OSC = 0.3 Hz, ``g_i = phi_1,perp(i) / max |phi_1,perp|`` the
  transverse profile of mode 1, s = 0.35 and xi independent standard normal draws per node and
  frame: the polarity field oscillates along mode 1 (M_perp oscillates at 0.3 Hz, M_par stays at
  the random level), i.e. the "oscillating" regime;
- positions: reference + ``0.25 sin(2 pi f t) phi_1 / max|phi_1|`` lattice spacings (the
  displacement lags the polarity by a quarter period) + isotropic Gaussian localisation noise of
  0.5 px;
- missing detections (NaN x, y, theta, rows kept): 1 % of the detections at random, node 5 in
  frames 300-302, and 20 of the 24 nodes in frames 600-601 (frames that the analysis drops and
  then interpolates over).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from hexbug_tracking.io.metadata import Metadata, Structure
from hexbug_tracking.io.tracks import tracks_from_arrays, write_tracks
from hexbug_tracking.lattice import Ladder, normal_modes

SEED = 20240612
WIDTH, LENGTH, PRESTRETCH = 2, 12, 1.28
FPS, N_FRAMES = 20.0, 1000
F_OSC = 0.3
ROTATION_DEG = 4.0
SPACING_PX = 60.0
ORIGIN_PX = (150.0, 200.0)
POLARITY_NOISE = 0.35
DISPLACEMENT_AMPLITUDE = 0.25  # lattice spacings, at the node of largest mode weight
LOCALISATION_NOISE_PX = 0.5
MISSING_FRACTION = 0.01


def make_sample_tracks(seed: int = SEED) -> pd.DataFrame:
    """The sample tracks table (pixels, seconds) with its truth in the metadata's ``parameters``."""
    rng = np.random.default_rng(seed)
    network = Ladder(WIDTH, LENGTH, PRESTRETCH)
    phi1 = normal_modes(network).vectors[:, 0].reshape(-1, 2)  # (N, 2) par, perp
    n = network.n_nodes
    t = np.arange(N_FRAMES) / FPS
    c = np.cos(2 * np.pi * F_OSC * t)
    g = phi1[:, 1] / np.abs(phi1[:, 1]).max()
    n_par = POLARITY_NOISE * rng.standard_normal((N_FRAMES, n))
    n_perp = c[:, None] * g[None, :] + POLARITY_NOISE * rng.standard_normal((N_FRAMES, n))
    psi = np.arctan2(n_perp, n_par)  # angle from e_par, lattice frame
    rot = np.radians(ROTATION_DEG)
    theta = np.angle(np.exp(1j * (psi + rot)))  # image frame, wrapped to (-pi, pi]
    e_par = np.array([np.cos(rot), np.sin(rot)])
    e_perp = np.array([-np.sin(rot), np.cos(rot)])
    basis = np.vstack([e_par, e_perp])  # rows
    reference = np.asarray(ORIGIN_PX) + SPACING_PX * network.positions @ basis
    u = DISPLACEMENT_AMPLITUDE * np.sin(2 * np.pi * F_OSC * t)[:, None, None] * phi1[None] / np.abs(phi1).max()
    pos = reference[None] + SPACING_PX * u @ basis + LOCALISATION_NOISE_PX * rng.standard_normal((N_FRAMES, n, 2))
    missing = rng.random((N_FRAMES, n)) < MISSING_FRACTION
    missing[300:303, 5] = True
    missing[600:602, rng.choice(n, size=20, replace=False)] = True
    pos[missing] = np.nan
    theta[missing] = np.nan
    meta = Metadata(
        structure=Structure(WIDTH, LENGTH, PRESTRETCH), fps=FPS, units="px", time_unit="s",
        source="synthetic: sample_data/make_sample_tracks.py", producer="sample_data/make_sample_tracks.py",
        parameters={"seed": seed, "f_osc_hz": F_OSC, "rotation_deg": ROTATION_DEG,
                    "spacing_px": SPACING_PX, "origin_px": list(ORIGIN_PX), "polarity_noise": POLARITY_NOISE,
                    "displacement_amplitude": DISPLACEMENT_AMPLITUDE,
                    "localisation_noise_px": LOCALISATION_NOISE_PX, "missing_fraction": MISSING_FRACTION,
                    "oscillating_mode": 1, "regime": "oscillating",
                    "true_reference_positions": reference.tolist()})
    return tracks_from_arrays(pos, theta, meta, time=t)


def main() -> Path:
    path = Path(__file__).resolve().parent / "sample_tracks.parquet"
    write_tracks(make_sample_tracks(), path)
    print(f"wrote {path} ({path.stat().st_size / 1024:.0f} kB)")
    return path


if __name__ == "__main__":
    main()
