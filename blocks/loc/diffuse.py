"""Take the diffuse sound field's share out of smoothed cross-spectra (coherent-to-diffuse estimation).

Between two microphones ``d`` apart, a spherically isotropic (diffuse) field -- late reverberation,
babble -- has the real coherence ``Gamma = sin(w d / c) / (w d / c)``: the coherence of a plane wave
arriving broadside, at zero delay.  A localizer that sums pair correlations therefore sees diffuse sound
as a source where every pair's delay is zero.  For a 3-D array no direction has all delays zero and the
pull averages out; for a planar array it is the plane's normal, and on a board a few centimetres across
(``Gamma`` near 1 up to several kHz) every talker's peak is pulled towards it: tracks come out at the
right azimuth but 10-20 degrees too high in a reverberant room.

Model a pair's smoothed coherence as a unit-modulus direct part of weight ``w`` plus the diffuse one:
``gamma = w exp(j phi) + (1 - w) Gamma``.  Whatever the direction ``phi``, ``|gamma - (1 - w) Gamma| = w``
fixes ``w`` (the direction-independent coherent-to-diffuse estimate of Schwarz and Kellermann, 2015,
written as the root of a quadratic); the direct part ``gamma - (1 - w) Gamma`` is what the pair's
correlation should be made of, and its weight ``w`` says how much of the bin is direct sound.

The pairs' spectra are whitened (PHAT) before they are averaged, and for stationary Gaussian signals
whitening shrinks a coherence ``rho`` to ``(E(rho) - (1 - rho^2) K(rho)) / rho`` (complete elliptic
integrals), which would call for a smaller ``Gamma``.  Speech is neither: measured on the dev split's scenes
of the six planar boards and the cube (67 scenes; smoothing 0.2 s, the band up to Nyquist; the share of
talker frames with a potential within 10 degrees), the plain
``Gamma`` gives 0.524, ``Gamma`` through that shrinkage 0.499, the coherence mapped back
through its inverse 0.491, and no removal 0.439.  Presumably (not measured apart) the extra taken out also
offsets part of the pull of the floor's and ceiling's reflections, which fold onto the same side of a
horizontal board.
"""

from __future__ import annotations

import numpy as np

EPS = np.float32(1e-12)


def diffuse_coherence(pair_vectors: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Each pair's diffuse-field coherence at each band bin.

    Parameters
    ----------
    pair_vectors : numpy.ndarray
        ``(P, 3)`` microphone separations divided by the speed of sound, s.
    omega : numpy.ndarray
        ``(Kb,)`` angular frequencies, rad/s.

    Returns
    -------
    numpy.ndarray
        ``(P, 1, Kb)`` float32, ``sinc(w d / c)`` (broadcasts over frames).
    """
    x = np.linalg.norm(pair_vectors, axis=1)[:, None] * omega[None, :]
    return np.sinc(x / np.pi).astype(np.float32)[:, None, :]


def remove_diffuse(cross: np.ndarray, gamma_diffuse: np.ndarray) -> None:
    """Replace smoothed cross-spectra by their estimated direct parts, in place.

    Parameters
    ----------
    cross : numpy.ndarray
        ``(3, P, T, Kb)`` float32 from ``srp_phat.cross_spectra`` after smoothing: real part, imaginary
        part and magnitude sum (the average of ``|Y_i| |Y_j|``, so that ``|C| <= magnitude``).
    gamma_diffuse : numpy.ndarray
        ``(P, 1, Kb)`` from :func:`diffuse_coherence`.

    Notes
    -----
    With ``a = gamma - Gamma``, ``w`` is the positive root of ``(1 - Gamma^2) w^2 - 2 Gamma Re(a) w - |a|^2``,
    computed as ``|a|^2 / (D - Gamma Re a)``, ``D = sqrt(Gamma^2 Re(a)^2 + (1 - Gamma^2) |a|^2)``: stable as
    ``Gamma`` tends to 1.  The magnitude becomes ``w`` times the old one, so later steps (the CLEAN removal's
    mean weights) see how much direct sound each bin holds.
    """
    cr, ci, mag = cross[0], cross[1], cross[2]
    g = gamma_diffuse
    inv = np.float32(1.0) / np.maximum(mag, EPS)
    gr, gi = cr * inv, ci * inv
    ar = gr - g
    ai = gi
    a2 = ar * ar + ai * ai
    gar = g * ar
    d = np.sqrt(gar * gar + (np.float32(1.0) - g * g) * a2)
    w = a2 / np.maximum(d - gar, EPS)
    np.clip(w, 0.0, 1.0, out=w)
    np.multiply(ar + w * g, mag, out=cr)     # the direct part, gamma - (1 - w) Gamma, on the magnitude scale
    np.multiply(ai, mag, out=ci)
    mag *= w
