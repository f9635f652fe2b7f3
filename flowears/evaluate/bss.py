"""Source-to-distortion and source-to-interference ratios by projection (the BSS Eval decomposition).

An estimate e is split as e = s_target + e_interf + e_artif, where s_target is its least-squares
projection on delayed copies (``taps`` lags) of the target reference, s_target + e_interf its projection on
delayed copies of all references, and e_artif the rest (Vincent, Gribonval & Fevotte, IEEE TASLP 2006;
the time-invariant-filter variant of BSS Eval v3). The Gram matrix of the references is factored once and
reused for every estimate scored against the same references (the mixture channel, the separated and the
post-filtered signals), which makes a per-source score cheap.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.fft import irfft, next_fast_len, rfft


def _db(num: float, den: float) -> float:
    """``10 log10(num / den)`` with a floor so that a perfect estimate gives a large finite number."""
    tiny = np.finfo(float).tiny
    # the difference of the logarithms: the ratio itself overflows when the denominator is near the floor
    return float(10.0 * (np.log10(max(num, tiny)) - np.log10(max(den, tiny))))


class Projector:
    """Projections on the span of delayed references.

    Parameters
    ----------
    references : numpy.ndarray
        ``(J, n)`` reference signals (sources), same sample rate as the estimates.
    taps : int
        Number of lags of the distortion filter (512, as in BSS Eval).
    lead : int
        How many of those lags are advances rather than delays: the estimate may lead a reference by up to
        ``lead`` samples (a beamformer steered to the array centre leads the far microphones). 0 gives
        exactly the causal filter of BSS Eval.
    """

    def __init__(self, references: np.ndarray, taps: int = 512, lead: int = 0):
        refs = np.atleast_2d(np.asarray(references, float))
        if not 0 <= lead < taps:
            raise ValueError(f"lead must be in [0, taps), got {lead} for {taps} taps")
        self.taps, self.lead = taps, lead
        self.n = refs.shape[1]
        self.n_src = refs.shape[0]
        # estimate delayed by `lead` against references: lags 0..taps-1 then cover -lead..taps-1-lead
        self.length = self.n + lead + taps - 1
        self.nfft = next_fast_len(self.length + taps, real=True)
        self.ref_f = rfft(refs, n=self.nfft, axis=1)
        self.energy = np.sum(refs ** 2, axis=1)
        gram = np.zeros((self.n_src * taps, self.n_src * taps))
        for i in range(self.n_src):
            for k in range(i, self.n_src):
                # r[tau] = sum_t ref_i[t] ref_k[t - tau]; block (i, k)[a, b] = r[b - a]
                r = irfft(self.ref_f[i] * np.conj(self.ref_f[k]), n=self.nfft)
                col = np.concatenate([[r[0]], r[-1:-taps:-1]])  # r[0], r[-1], ..., r[-(taps-1)]
                block = scipy.linalg.toeplitz(col, r[:taps])
                gram[i * taps:(i + 1) * taps, k * taps:(k + 1) * taps] = block
                gram[k * taps:(k + 1) * taps, i * taps:(i + 1) * taps] = block.T
        # a whisper of diagonal loading keeps band-limited references (empty octaves) solvable
        load = 1e-9 * float(np.mean(np.diag(gram))) if gram.size else 0.0
        self._all = scipy.linalg.cho_factor(gram + load * np.eye(gram.shape[0]), check_finite=False)
        self._single = [scipy.linalg.cho_factor(gram[i * taps:(i + 1) * taps, i * taps:(i + 1) * taps]
                                                + load * np.eye(taps), check_finite=False)
                        for i in range(self.n_src)]

    def _delayed(self, estimate: np.ndarray) -> np.ndarray:
        est = np.zeros(self.length)
        est[self.lead:self.lead + self.n] = np.asarray(estimate, float)[: self.n]
        return est

    def _corr(self, est_f: np.ndarray, i: int) -> np.ndarray:
        # c[tau] = sum_t est[t] ref_i[t - tau], tau = 0..taps-1
        return irfft(est_f * np.conj(self.ref_f[i]), n=self.nfft)[: self.taps]

    def _filter(self, coef: np.ndarray, sources: list[int]) -> np.ndarray:
        out_f = np.zeros(self.nfft // 2 + 1, complex)
        for n, i in enumerate(sources):
            out_f += rfft(coef[n * self.taps:(n + 1) * self.taps], n=self.nfft) * self.ref_f[i]
        return irfft(out_f, n=self.nfft)[: self.length]

    def decompose(self, estimate: np.ndarray,
                  target: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Split an estimate into target, interference and artefact parts.

        Parameters
        ----------
        estimate : numpy.ndarray
            ``(n,)`` the signal to score (longer ones are cut, shorter ones zero-padded).
        target : int
            Index of the reference it estimates.

        Returns
        -------
        est, s_target, e_interf, e_artif : numpy.ndarray
            ``(n + lead + taps - 1,)`` each; ``est = s_target + e_interf + e_artif``.
        """
        est = self._delayed(estimate)
        est_f = rfft(est, n=self.nfft)
        b_target = self._corr(est_f, target)
        s_target = self._filter(scipy.linalg.cho_solve(self._single[target], b_target), [target])
        b_all = np.concatenate([self._corr(est_f, i) for i in range(self.n_src)])
        s_all = self._filter(scipy.linalg.cho_solve(self._all, b_all), list(range(self.n_src)))
        return est, s_target, s_all - s_target, est - s_all

    def score(self, estimate: np.ndarray, target: int) -> dict[str, float]:
        """SDR, SIR and SAR of an estimate of reference ``target``, dB."""
        est, s_t, e_i, e_a = self.decompose(estimate, target)
        e_s = float(np.sum(s_t ** 2))
        return {"sdr_db": _db(e_s, float(np.sum((e_i + e_a) ** 2))),
                "sir_db": _db(e_s, float(np.sum(e_i ** 2))),
                "sar_db": _db(float(np.sum((s_t + e_i) ** 2)), float(np.sum(e_a ** 2)))}


def sdr_sir(references: np.ndarray, estimate: np.ndarray, target: int, taps: int = 512,
            lead: int = 0) -> dict[str, float]:
    """SDR, SIR, SAR (dB) of one estimate against references; see :class:`Projector`.

    Parameters
    ----------
    references : numpy.ndarray
        ``(J, n)`` all sources' reference signals.
    estimate : numpy.ndarray
        ``(n,)`` the estimate of ``references[target]``.
    """
    return Projector(references, taps, lead).score(estimate, target)
