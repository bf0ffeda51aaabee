"""Head and tail: each Hexbug's heading from its body axis and all the evidence over the recording.

A frame shows a Hexbug's body axis, an angle modulo pi; which end is the head is decided for the
whole recording at once, from three kinds of evidence, each a number per frame that is positive
when the head is at the ``+axis`` end:

- the **marker**: the offset of the marker's centroid from the body's, along the axis, on frames
  where enough of the marker is seen (:mod:`hexbug_tracking.detect.appearance`);
- the **body offset**: a Hexbug pushes against the front of its ring, so its body's centroid sits
  ahead of the ring's centre;
- the **motion**: a Hexbug pushes its ring forward (``du/dt = Pi n - M u``): the ring's velocity
  correlates positively with its heading, everywhere but in a frozen state.

Each kind is modelled, node by node, as ``N(s mu, sigma^2)`` with ``s = +1`` or ``-1`` the unknown
side of the head, its log-likelihood ratio ``2 mu x / sigma^2`` divided by the evidence's
correlation time in frames (consecutive frames are not independent), ``mu`` and ``sigma`` estimated
from the recording (moments of the symmetric two-Gaussian mixture, then refined once on the
decoded headings). The head's side then follows a two-state hidden Markov chain along the frames:
from one frame to the next the heading turns by a wrapped normal angle (its spread estimated from
the data, widened over missing frames and by the axis's measurement error), with a small floor
for fast turns and blurred frames; forward-backward gives every frame's posterior probability of
its chosen side. Where the motion explains the turns (a Hexbug turns toward its ring's velocity,
``d theta / dt = Pi n x du/dt``; far above threshold by tens of degrees per frame), the turn is
centred on the one ``n x du`` predicts, with the residuals' much narrower spread: a turn the
other side would need is then told apart even when it is as large as the true one
(:func:`_turn_model`). The evidence is weighed over the whole recording, and re-weighed after every
occlusion, fast turn or blurred frame, where the chain's coupling is weak.

The physics also checks the marker: when the body offset and the motion say, over all nodes, that
the marker sits at the tail, its sign is turned and the caller is told.

:func:`resolve_headings` returns the headings, each frame's posterior and each node's
``sign_confidence``: the lowest posterior of its chosen side, averaged over any
:data:`CONFIDENCE_WINDOW` consecutive frames (a node flipped for that many frames in a row has a low
confidence). Where every kind of evidence vanishes (no marker, a frozen ladder, no body offset) the
confidence is low, and says so, rather than guessed.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .engine import resolve_engine

__all__ = ["resolve_headings", "HeadingResult", "CONFIDENCE_WINDOW", "LOW_CONFIDENCE", "MARKER_SEEN_FRACTION"]

#: The marker counts as seen when its summed weight reaches this fraction of the node's full area.
MARKER_SEEN_FRACTION = 0.3
#: Frames over which the per-frame posterior is averaged for a node's sign_confidence.
CONFIDENCE_WINDOW = 5
#: Below this sign_confidence a node's head/tail is reported as uncertain.
LOW_CONFIDENCE = 0.9
#: Probability floor of a turn the wrapped-normal turning model finds impossible (fast turns, blur).
TURN_FLOOR = 1e-3
#: Largest |log-likelihood ratio| one frame's evidence may contribute.
MAX_FRAME_LLR = 12.0
#: The motion's prediction of the turns is used when it narrows their spread below this fraction.
DRIVE_MIN_GAIN = 0.7


class HeadingResult:
    """What :func:`resolve_headings` found.

    Attributes
    ----------
    theta : (T, N) float array
        Heading (tail-to-head angle), radians in (-pi, pi]; NaN where the axis was not measured.
    posterior : (T, N) float array
        Posterior probability of the chosen side, 0.5..1 (NaN where not measured).
    sign_confidence : (N,) float array
        Lowest posterior of each node averaged over CONFIDENCE_WINDOW consecutive measured frames.
    evidence : dict
        Per kind (``marker``, ``body``, ``motion``): the (N,) estimated ``mu``, ``sigma`` and
        correlation time ``tau``, and ``z``, the total evidence of each node for its decoded
        heading in standard deviations (0 where the kind is absent).
    marker_at_tail : bool
        The body offset and the motion put the markers at the tails (their sign was turned).
    """

    def __init__(self, theta, posterior, sign_confidence, evidence, marker_at_tail):
        self.theta = theta
        self.posterior = posterior
        self.sign_confidence = sign_confidence
        self.evidence = evidence
        self.marker_at_tail = marker_at_tail

    def summary(self) -> dict:
        """JSON-ready per-node confidence and the nodes whose head/tail is uncertain."""
        conf = np.where(np.isfinite(self.sign_confidence), self.sign_confidence, 0.0)
        return {"sign_confidence": [round(float(c), 4) for c in conf],
                "uncertain_heading_nodes": [int(i) for i in np.flatnonzero(conf < LOW_CONFIDENCE)],
                "heading_evidence_z": {k: [round(float(z), 2) for z in v["z"]] for k, v in self.evidence.items()},
                "marker_at_tail": bool(self.marker_at_tail)}


def _nanmean(x):
    """Column means of x (T, N) over its finite values; NaN (silently) for a column without any."""
    n = np.isfinite(x).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.nansum(x, axis=0) / n, np.nan)


def _nanstd(x):
    """Column standard deviations of x (T, N) over its finite values (NaN for a column without any)."""
    return np.sqrt(_nanmean((x - _nanmean(x)) ** 2))


def _mixture_moments(x):
    """mu >= 0, sigma of the symmetric mixture N(+-mu, sigma^2) from the 2nd and 4th moments of x (M, N)."""
    m2, m4 = _nanmean(x * x), _nanmean(x ** 4)
    mu = np.sqrt(np.sqrt(np.clip((3 * m2 * m2 - m4) / 2, 0, None)))
    sigma = np.sqrt(np.clip(m2 - mu * mu, 1e-12 * np.nan_to_num(m2) + 1e-300, None))
    return np.nan_to_num(mu), np.nan_to_num(sigma, nan=1.0)


def _correlation_time(r, max_lag=200):
    """Integrated correlation time (frames, >= 1) of each column of r (T, N), NaN rows skipped."""
    t, n = r.shape
    tau = np.ones(n)
    for i in range(n):
        x = r[:, i]
        ok = np.isfinite(x)
        if ok.sum() < 20:
            continue
        x = np.where(ok, x - x[ok].mean(), 0.0)
        var = (x * x).sum()
        if not var > 0:
            continue
        acc = 1.0
        for lag in range(1, min(max_lag, t // 4)):
            rho = (x[lag:] * x[:-lag]).sum() / var
            if rho < 0.05:
                break
            acc += 2 * rho
        tau[i] = acc
    return tau


def _llr(x, mu, sigma, tau):
    """Per-frame log-likelihood ratio of head at +axis vs -axis, NaN -> 0."""
    out = 2 * mu * x / (sigma * sigma * tau)
    return np.clip(np.nan_to_num(out), -MAX_FRAME_LLR, MAX_FRAME_LLR)


def _turn_spread(axis):
    """Typical heading change per frame (radians) of each node: robust, from axis changes modulo pi."""
    d = np.diff(axis, axis=0)
    d = np.abs(np.angle(np.exp(2j * d))) / 2  # smallest axis change
    med = np.array([np.median(c[np.isfinite(c)]) if np.isfinite(c).any() else 1.0 for c in d.T])
    return np.clip(med / 0.6745, 1e-3, 1.0)


def _decode(axis, llr, spread, sigma_axis, drive=None, engine="auto"):
    """Forward-backward over frames of the two-state chain; returns side (+1/-1) and posterior (T, N).

    State 0 is the head at the ``+axis`` end, state 1 at the other. From one seen frame to the next
    the heading turns by a wrapped normal angle of spread ``spread`` (N,) or (T, N) (per node, or per
    node and frame), centred on 0, or with ``drive`` (T, N) on the turn the motion predicts
    (:func:`_turn_model`): ``drive[k]`` when the head was at ``+axis`` on frame ``k - 1``,
    ``-drive[k]`` when it was at the other end. ``engine="numba"`` (the default) runs the compiled
    kernel :func:`_decode_kernel`, node by node; ``"numpy"`` this plain reference, frame by frame
    over all nodes (same values).
    """
    t, n = axis.shape
    spread = np.broadcast_to(spread, (t, n))
    drive = np.zeros((t, n)) if drive is None else np.nan_to_num(drive)
    if resolve_engine(engine) == "numba":
        return _decode_kernel(np.ascontiguousarray(axis, np.float64), np.ascontiguousarray(llr, np.float64),
                              np.ascontiguousarray(spread, np.float64), np.ascontiguousarray(sigma_axis, np.float64),
                              np.ascontiguousarray(drive, np.float64), TURN_FLOOR)
    seen = np.isfinite(axis)
    log_fwd = np.zeros((t, n, 2))
    prev_axis = np.full(n, np.nan)
    prev_sig = np.zeros(n)
    gap = np.zeros(n)
    trans = np.zeros((t, n, 2, 2))  # log p(side on this frame | side on the last seen frame): [from, to]
    emit = np.stack([llr / 2, -llr / 2], axis=-1)
    state = np.full((n, 2), -np.log(2.0))
    for k in range(t):
        ok = seen[k]
        have = ok & np.isfinite(prev_axis)
        d = np.angle(np.exp(1j * (axis[k] - prev_axis)))  # the heading's turn if the side stays
        var = spread[k] ** 2 * (gap + 1) + prev_sig ** 2 + np.nan_to_num(sigma_axis[k]) ** 2
        mean = np.where(gap == 0, drive[k], 0.0)
        for i, sign in enumerate((1.0, -1.0)):
            stay = np.exp(-np.angle(np.exp(1j * (d - sign * mean))) ** 2 / (2 * var))
            switch = np.exp(-np.angle(np.exp(1j * (d + np.pi - sign * mean))) ** 2 / (2 * var))
            p_stay = np.where(have, (1 - 2 * TURN_FLOOR) * np.nan_to_num(stay / (stay + switch), nan=0.5)
                              + TURN_FLOOR, 0.5)
            trans[k, :, i, i], trans[k, :, i, 1 - i] = np.log(p_stay), np.log1p(-p_stay)
        new = np.stack([np.logaddexp(state[:, 0] + trans[k, :, 0, j], state[:, 1] + trans[k, :, 1, j])
                        for j in range(2)], axis=-1)
        new = new + emit[k]
        new -= np.logaddexp(new[:, 0], new[:, 1])[:, None]
        state = np.where(ok[:, None], new, state)
        log_fwd[k] = state
        prev_axis = np.where(ok, axis[k], prev_axis)
        prev_sig = np.where(ok, np.nan_to_num(sigma_axis[k]), prev_sig)
        gap = np.where(ok, 0, gap + 1)
    # backward pass over each node's seen frames
    back = np.zeros((n, 2))
    post = np.full((t, n), np.nan)
    side = np.zeros((t, n))
    next_trans = np.zeros((n, 2, 2))
    next_emit = np.zeros((n, 2))
    have_next = np.zeros(n, bool)
    for k in range(t - 1, -1, -1):
        ok = seen[k]
        nb = np.stack([np.logaddexp(next_trans[:, i, 0] + next_emit[:, 0] + back[:, 0],
                                    next_trans[:, i, 1] + next_emit[:, 1] + back[:, 1]) for i in range(2)], axis=-1)
        nb = np.where(have_next[:, None], nb, 0.0)
        nb -= np.logaddexp(nb[:, 0], nb[:, 1])[:, None]
        lp = log_fwd[k] + nb
        p_plus = 1.0 / (1.0 + np.exp(np.clip(lp[:, 1] - lp[:, 0], -700, 700)))
        post[k] = np.where(ok, np.maximum(p_plus, 1 - p_plus), np.nan)
        side[k] = np.where(ok, np.where(p_plus >= 0.5, 1.0, -1.0), 0.0)
        back = np.where(ok[:, None], nb, back)
        next_trans = np.where(ok[:, None, None], trans[k], next_trans)
        next_emit = np.where(ok[:, None], emit[k], next_emit)
        have_next |= ok
    return side, post


@numba.njit(cache=True, nogil=True)
def _logaddexp(a, b):
    m = max(a, b)
    return m + math.log1p(math.exp(-abs(a - b)))


@numba.njit(cache=True, nogil=True)
def _wrap(x):
    return math.atan2(math.sin(x), math.cos(x))


@numba.njit(cache=True, nogil=True)
def _decode_kernel(axis, llr, spread, sigma_axis, drive, floor):
    """:func:`_decode` compiled: each node's chain forward then backward over its seen frames."""
    t, n = axis.shape
    side = np.zeros((t, n))
    post = np.full((t, n), np.nan)
    fwd = np.empty((t, 2))
    trans = np.zeros((t, 2, 2))
    for i in range(n):
        s0 = s1 = -math.log(2.0)
        prev_axis, prev_sig, gap = np.nan, 0.0, 0
        for k in range(t):
            if not math.isfinite(axis[k, i]):
                gap += 1
                fwd[k, 0], fwd[k, 1] = s0, s1
                continue
            sig = sigma_axis[k, i] if math.isfinite(sigma_axis[k, i]) else 0.0
            if math.isfinite(prev_axis):
                d = _wrap(axis[k, i] - prev_axis)
                var = spread[k, i] ** 2 * (gap + 1) + prev_sig ** 2 + sig ** 2
                mean = drive[k, i] if gap == 0 else 0.0
                for j in range(2):
                    sign = 1.0 if j == 0 else -1.0
                    stay = math.exp(-_wrap(d - sign * mean) ** 2 / (2 * var))
                    switch = math.exp(-_wrap(d + math.pi - sign * mean) ** 2 / (2 * var))
                    ratio = stay / (stay + switch) if stay + switch > 0 else 0.5
                    p_stay = (1 - 2 * floor) * ratio + floor
                    trans[k, j, j], trans[k, j, 1 - j] = math.log(p_stay), math.log1p(-p_stay)
            else:
                for j in range(2):
                    trans[k, j, 0] = trans[k, j, 1] = math.log(0.5)
            n0 = _logaddexp(s0 + trans[k, 0, 0], s1 + trans[k, 1, 0]) + llr[k, i] / 2
            n1 = _logaddexp(s0 + trans[k, 0, 1], s1 + trans[k, 1, 1]) - llr[k, i] / 2
            norm = _logaddexp(n0, n1)
            s0, s1 = n0 - norm, n1 - norm
            fwd[k, 0], fwd[k, 1] = s0, s1
            prev_axis, prev_sig, gap = axis[k, i], sig, 0
        b0 = b1 = 0.0
        have_next = False
        nxt = -1
        for k in range(t - 1, -1, -1):
            if not math.isfinite(axis[k, i]):
                continue
            if have_next:
                e0, e1 = llr[nxt, i] / 2, -llr[nxt, i] / 2
                nb0 = _logaddexp(trans[nxt, 0, 0] + e0 + b0, trans[nxt, 0, 1] + e1 + b1)
                nb1 = _logaddexp(trans[nxt, 1, 0] + e0 + b0, trans[nxt, 1, 1] + e1 + b1)
                norm = _logaddexp(nb0, nb1)
                b0, b1 = nb0 - norm, nb1 - norm
            else:
                b0 = b1 = -math.log(2.0)
            diff = min(max((fwd[k, 1] + b1) - (fwd[k, 0] + b0), -700.0), 700.0)
            p_plus = 1.0 / (1.0 + math.exp(diff))
            post[k, i] = max(p_plus, 1 - p_plus)
            side[k, i] = 1.0 if p_plus >= 0.5 else -1.0
            have_next = True
            nxt = k
    return side, post


def _turn_model(axis, side, positions, spread):
    """The turn the motion predicts, where it explains the turning: ``(spread, drive)`` or None.

    A Hexbug turns toward its ring's velocity (``d theta / dt = Pi n x du/dt``, the self-alignment
    of ``eq:N_harmonic_approx``): the heading's turn from frame ``k - 1`` to ``k`` is regressed on
    ``n_{k-1} x (u_k - u_{k-1})`` over the decoded headings ``side`` (one gain for all nodes, refitted
    once without the turns beyond 3 robust standard deviations, e.g. the flipped frames of a first
    decoding). ``drive`` (T, N) is the predicted turn with the head at the ``+axis`` end on frame
    ``k - 1`` (NaN where unknown), ``spread`` (T, N) the residuals' robust spread per node where the
    drive is known and the plain ``spread`` elsewhere. None when the prediction narrows the turns by
    less than :data:`DRIVE_MIN_GAIN` (noise-driven turning, a frozen ladder): the chain then keeps
    its turns centred on 0.
    """
    heading = axis + np.where(side < 0, np.pi, 0.0)
    turn = np.angle(np.exp(1j * np.diff(heading, axis=0)))
    step = np.diff(positions, axis=0)
    torque = np.cos(axis[:-1]) * step[..., 1] - np.sin(axis[:-1]) * step[..., 0]  # u_axis x du, head at +axis
    x = torque * side[:-1]
    ok = np.isfinite(turn) & np.isfinite(x)
    if ok.sum() < 20 or not np.any(x[ok] != 0):
        return None
    gain = np.sum(turn[ok] * x[ok]) / np.sum(x[ok] ** 2)
    resid = np.where(ok, turn - gain * x, np.nan)
    keep = ok & (np.abs(resid) <= 3 * 1.4826 * np.nanmedian(np.abs(resid)))
    gain = np.sum(turn[keep] * x[keep]) / np.sum(x[keep] ** 2)
    resid = np.where(ok, turn - gain * x, np.nan)
    narrow = np.array([1.4826 * np.median(np.abs(c[np.isfinite(c)])) if np.isfinite(c).any() else np.nan
                       for c in resid.T])
    narrow = np.clip(np.nan_to_num(narrow, nan=1.0), 1e-3, 1.0)
    if not np.median(narrow) < DRIVE_MIN_GAIN * np.median(spread):
        return None
    drive = np.full(axis.shape, np.nan)
    drive[1:] = gain * torque
    known = np.isfinite(drive)
    return np.where(known, narrow[None], spread[None]), drive


def _window_min(post, window):
    """Lowest mean of ``window`` consecutive finite values of each column (NaN when none)."""
    out = np.full(post.shape[1], np.nan)
    for i in range(post.shape[1]):
        p = post[np.isfinite(post[:, i]), i]
        if len(p):
            w = min(window, len(p))
            c = np.convolve(p, np.ones(w) / w, mode="valid")
            out[i] = c.min()
    return out


def resolve_headings(axis, positions, *, body=None, marker=None, marker_weight=None, marker_area=None,
                     sigma_axis=None) -> HeadingResult:
    """Headings of every node over a recording from its body axes and the evidence (module docstring).

    Parameters
    ----------
    axis : (T, N) float array
        Body axis of each Hexbug, radians modulo pi (any representative); NaN where not measured.
    positions : (T, N, 2) float array
        Ring centres (any length unit; frames on a regular clock, NaN where missing).
    body : (T, N, 2) float array, optional
        Body centroid relative to the ring centre (same unit).
    marker : (T, N, 2) float array, optional
        Marker centroid relative to the ring centre (NaN where no marker pixel).
    marker_weight : (T, N) float array, optional
        Summed marker weight; with ``marker_area`` (N,), the marker counts where it reaches
        :data:`MARKER_SEEN_FRACTION` of the area.
    sigma_axis : (T, N) float array, optional
        Standard error of the axis (radians).

    Returns
    -------
    HeadingResult

    Examples
    --------
    A Hexbug driving its ring along +x, heading +x, its body a little ahead; the axis is given
    modulo pi, once as 0 and once as pi:

    >>> t = np.arange(200.0)
    >>> axis = np.where(t % 2 == 0, 0.0, np.pi)[:, None]
    >>> pos = np.stack([0.3 * t + 0.2 * np.sin(t), 0 * t], -1)[:, None, :]
    >>> body = np.tile([[[1.0, 0.0]]], (200, 1, 1)) + np.random.default_rng(0).normal(0, 0.5, (200, 1, 2))
    >>> res = resolve_headings(axis, pos, body=body)
    >>> bool(np.allclose(res.theta, 0.0)), bool(res.sign_confidence[0] > 0.99)
    (True, True)
    """
    axis = np.asarray(axis, float)
    t, n = axis.shape
    u = np.stack([np.cos(axis), np.sin(axis)], axis=-1)
    positions = np.asarray(positions, float)
    sigma_axis = np.zeros((t, n)) if sigma_axis is None else np.asarray(sigma_axis, float)
    streams = {}
    if marker is not None and marker_weight is not None and marker_area is not None:
        seen = (np.asarray(marker_weight, float) >= MARKER_SEEN_FRACTION * np.asarray(marker_area, float)[None]) \
            & (np.asarray(marker_area, float)[None] > 0)
        rel = np.asarray(marker, float) - (np.asarray(body, float) if body is not None else 0.0)
        streams["marker"] = np.where(seen, (rel * u).sum(-1), np.nan)
    if body is not None:
        streams["body"] = (np.asarray(body, float) * u).sum(-1)
    velocity = np.full_like(positions, np.nan)
    velocity[1:-1] = (positions[2:] - positions[:-2]) / 2
    streams["motion"] = (velocity * u).sum(-1)
    spread = _turn_spread(axis)
    # first pass: each kind's strength from its magnitude alone; the body offset is a property of
    # the Hexbug type and pooled over the nodes
    params = {}
    for kind, x in streams.items():
        mu, sigma = _mixture_moments(x)
        if kind in ("body", "marker"):
            have = np.isfinite(x).sum(axis=0) > 0
            if have.any():
                mu = np.where(have, np.median(mu[have]), 0.0)
        params[kind] = [mu, sigma, np.ones(n)]
    def decode(kinds, marker_sign=1.0, turns=None):
        llr = sum(_llr(streams[k], *params[k]) * (marker_sign if k == "marker" else 1.0) for k in kinds)
        side, post = _decode(axis, llr, *((spread, sigma_axis) if turns is None else (turns[0], sigma_axis, turns[1])))
        return np.where(side != 0, side, np.nan), post

    # the physics checks the marker: where the body offset and the motion alone decide the headings
    # with confidence and the marker disagrees, over all nodes, the marker sits at the tail
    marker_sign = 1.0
    physics = [k for k in ("body", "motion") if k in streams]
    if "marker" in streams:
        signed, _ = decode(physics)
        z_phys = np.nansum(sum(_z(streams[k] * signed, params[k][2]) for k in physics))
        z_marker = _z(streams["marker"] * signed, params["marker"][2])
        n_marked = max(int(np.isfinite(z_marker).sum()), 1)
        if z_phys > 3 * np.sqrt(len(physics) * n) and np.nansum(z_marker) < -3 * np.sqrt(n_marked):
            marker_sign = -1.0
    turns = None
    for it in range(3):  # the third pass only where the motion predicts the turns (its gain refitted)
        if it == 2 and turns is None:
            break
        signed, post = decode(streams, marker_sign, turns)
        # refine: signed means, residual scatter and correlation time on the decoded headings
        for kind, x in streams.items():
            aligned = x * signed * (marker_sign if kind == "marker" else 1.0)
            mu, sigma = np.nan_to_num(_nanmean(aligned)), np.nan_to_num(_nanstd(aligned), nan=1.0)
            tau = _correlation_time(aligned - mu)
            mu = np.clip(mu, 0, None)  # the physics' sign: ahead, forward; the marker at the head
            if kind in ("body", "marker"):
                have = np.isfinite(aligned).sum(axis=0) > 1
                mu = np.where(have, np.median(mu[have]), 0.0) if have.any() else mu
            params[kind] = [mu, np.maximum(sigma, 1e-9), tau]
        turns = _turn_model(axis, np.nan_to_num(signed), positions, spread)
    side = np.nan_to_num(signed)
    theta = np.angle(np.exp(1j * (axis + np.where(side < 0, np.pi, 0.0))))
    theta = np.where(theta <= -np.pi, np.pi, theta)
    theta = np.where(np.isfinite(axis), theta, np.nan)
    evidence = {k: {"mu": params[k][0], "sigma": params[k][1], "tau": params[k][2],
                    "z": np.nan_to_num(_z(x * signed * (marker_sign if k == "marker" else 1.0), params[k][2]))}
                for k, x in streams.items()}
    return HeadingResult(theta, post, _window_min(post, CONFIDENCE_WINDOW), evidence, marker_sign < 0)


def _z(aligned, tau):
    """Total evidence for the decoded side, in standard deviations, per node (effective samples n / tau);
    NaN for a node with fewer than 3 values or no scatter."""
    n = np.isfinite(aligned).sum(axis=0)
    sd = _nanstd(aligned)
    ok = (n >= 3) & (sd > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(ok, _nanmean(aligned) / np.where(ok, sd, 1.0) * np.sqrt(n / tau), np.nan)
