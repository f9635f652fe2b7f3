"""Built-in speech: espeak-ng when installed, else a deterministic speech-like synthesizer.

The fallback is not intelligible speech; it has what localization, tracking and separation react to:
a voiced harmonic source with a falling F0 contour and per-syllable accents, vowel formants (female or
male values by the voice's variant), fricative and plosive noise, a syllabic envelope, and pauses
between words and sentences.  It is seeded from the voice and the text, so the same sentence always
gives the same samples.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import re
import shutil
import subprocess
from functools import lru_cache

import numpy as np
import soundfile as sf

ESPEAK_RATE = 22050  # Hz, espeak-ng's output rate


class SpeechError(RuntimeError):
    """espeak-ng refused a voice or failed."""


@lru_cache(maxsize=1)
def espeak_version() -> str | None:
    """espeak-ng's version line, or None when it is not installed.

    Asked of ``espeak-ng --version`` once per installed binary: the answer is kept in the cache folder
    (``espeak-version.json``) with the binary's path, size and modification time, since starting espeak-ng
    costs about 0.09 CPU-s, a quarter of a ``flowears check`` on the demo input, whose digest includes it.
    """
    exe = shutil.which("espeak-ng")
    if exe is None:
        return None
    try:
        st = os.stat(exe)
    except OSError:
        return None
    key = {"exe": exe, "size": st.st_size, "mtime_ns": st.st_mtime_ns}
    from flowears.sim import cache_dir  # not at import: flowears.sim imports this module

    record = cache_dir() / "espeak-version.json"
    try:
        kept = json.loads(record.read_text())
        if isinstance(kept, dict) and all(kept.get(k) == v for k, v in key.items()) and kept.get("version"):
            return str(kept["version"])
    except (OSError, ValueError):
        pass
    try:
        out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return None
    version = out.stdout.strip().split(" Data at")[0] or "espeak-ng"
    try:   # written whole or not at all (two processes may race: both write the same answer)
        record.parent.mkdir(parents=True, exist_ok=True)
        tmp = record.with_name(f".{record.name}.{os.getpid()}")
        tmp.write_text(json.dumps({**key, "version": version}))
        os.replace(tmp, record)
    except OSError:
        pass
    return version


def engine_for(requested: str) -> str:
    """The engine that will speak: ``requested`` ('espeak' or 'fallback'), or the best for 'auto'.

    Raises
    ------
    SpeechError
        'espeak' requested and espeak-ng is not installed.
    """
    if requested == "fallback":
        return "fallback"
    if espeak_version() is None:
        if requested == "espeak":
            raise SpeechError("engine 'espeak' asked for, but espeak-ng is not installed "
                              "(apt-get install espeak-ng), or use engine: auto")
        return "fallback"
    return "espeak"


def say(text: str, voice: str, rate: int, fs: int, engine: str) -> np.ndarray:
    """One sentence as a mono float64 signal at ``fs`` Hz, leading and trailing silence removed.

    Parameters
    ----------
    text : str
        The sentence.
    voice : str
        espeak-ng voice (``en-us+f5``); the fallback reads the variant (``+f``/``+m`` and its number).
    rate : int
        Words per minute.
    fs : int
        Output sample rate, Hz.
    engine : str
        'espeak' or 'fallback' (see :func:`engine_for`).
    """
    if engine == "espeak":
        x, rate_in = _espeak(text, voice, rate)
        g = math.gcd(int(fs), rate_in)
        from scipy import signal as sps  # slow to import: only when used

        x = sps.resample_poly(x, int(fs) // g, rate_in // g) if fs != rate_in else x
    else:
        x = fallback_speech(text, voice, rate, fs)
    return _trim(x)


def _espeak(text: str, voice: str, rate: int) -> tuple[np.ndarray, int]:
    exe = shutil.which("espeak-ng")
    if exe is None:
        raise SpeechError("espeak-ng is not installed")
    try:
        out = subprocess.run([exe, "-v", voice, "-s", str(int(rate)), "--stdout", "--", text],
                             capture_output=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise SpeechError(f"espeak-ng failed: {exc}") from None
    if out.returncode != 0 or len(out.stdout) < 100:
        msg = out.stderr.decode(errors="replace").strip() or f"exit code {out.returncode}"
        raise SpeechError(f"espeak-ng with voice {voice!r}: {msg}")
    x, rate_in = sf.read(io.BytesIO(out.stdout), dtype="float64")
    return (x if x.ndim == 1 else x[:, 0]), int(rate_in)


def _trim(x: np.ndarray) -> np.ndarray:
    nz = np.flatnonzero(np.abs(x) > 1e-4 * max(float(np.abs(x).max()), 1e-12))
    return x[nz[0]:nz[-1] + 1] if nz.size else x[:0]


# ----------------------------------------------------------------------------------- fallback speech

# Vowel formants F1, F2, F3 (Hz), adult female averages (Hillenbrand et al. 1995, rounded); male x 0.85.
_VOWELS = {"a": (850, 1450, 2800), "e": (620, 2250, 2950), "i": (440, 2700, 3300),
           "o": (580, 1000, 2750), "u": (470, 1200, 2700), "y": (500, 2400, 3000)}
_FRICATIVES = {"s": (4500, 8000), "z": (4000, 7500), "c": (4000, 7500), "x": (3000, 7000),
               "f": (1500, 7000), "v": (1500, 6000), "h": (800, 4000), "j": (2000, 5000)}
_PLOSIVES = {"p": 900, "b": 700, "t": 3500, "d": 3000, "k": 2000, "g": 1800, "q": 2000}
_SONORANTS = "lmnrw"


def _voice_params(voice: str) -> tuple[float, float]:
    """Mean F0 (Hz) and formant scale of a voice name: '+f<n>' female, '+m<n>' male (default female)."""
    m = re.search(r"\+([fm])(\d*)", voice)
    kind, num = (m.group(1), int(m.group(2) or 1)) if m else ("f", 1)
    if kind == "m":
        return 105.0 + 8.0 * (num % 5), 0.85
    return 195.0 + 9.0 * (num % 5), 1.0


def _syllables(word: str) -> list[tuple[str, str, str]]:
    """Split a word into (onset consonants, vowel group, coda consonants)."""
    word = re.sub(r"[^a-z]", "", word.lower())
    parts = re.findall(r"[^aeiouy]*[aeiouy]+|[^aeiouy]+$", word)
    out: list[tuple[str, str, str]] = []
    for p in parts:
        m = re.match(r"([^aeiouy]*)([aeiouy]*)", p)
        onset, nucleus = m.group(1), m.group(2)
        if not nucleus:  # trailing consonants: coda of the previous syllable
            if out:
                o, n, c = out[-1]
                out[-1] = (o, n, c + onset)
            else:
                out.append((onset, "e", ""))
            continue
        out.append((onset, nucleus, ""))
    return out


def _resonator(f: float, bw: float, fs: int) -> tuple[np.ndarray, np.ndarray]:
    r = math.exp(-math.pi * bw / fs)
    th = 2 * math.pi * f / fs
    a = np.array([1.0, -2 * r * math.cos(th), r * r])
    b0 = (1 - r) * abs(1 - r * complex(math.cos(2 * th), -math.sin(2 * th)))  # unit gain at the peak
    return np.array([b0]), a


def _bandnoise(rng: np.random.Generator, n: int, lo: float, hi: float, fs: int) -> np.ndarray:
    from scipy import signal as sps

    hi = min(hi, 0.45 * fs)
    lo = min(lo, 0.5 * hi)
    sos = sps.butter(2, [lo, hi], btype="bandpass", fs=fs, output="sos")
    return sps.sosfilt(sos, rng.standard_normal(n))


def _ramp(n: int, attack: int, release: int) -> np.ndarray:
    env = np.ones(n)
    a, r = min(attack, n // 2), min(release, n // 2)
    if a:
        env[:a] = 0.5 - 0.5 * np.cos(np.pi * np.arange(a) / a)
    if r:
        env[n - r:] = 0.5 + 0.5 * np.cos(np.pi * np.arange(r) / r)
    return env


def fallback_speech(text: str, voice: str, rate: int, fs: int) -> np.ndarray:
    """Deterministic speech-like signal for a sentence (see the module docstring).

    Parameters
    ----------
    text : str
        Sentence; words give syllables (vowel groups), letters choose formants and consonant noise.
    voice : str
        Voice name; only its variant is read (``+f<n>``: F0 195-231 Hz; ``+m<n>``: 105-137 Hz).
    rate : int
        Words per minute (150 gives syllables of about 0.2 s).
    fs : int
        Sample rate, Hz.

    Returns
    -------
    numpy.ndarray
        ``(n,)`` float64, peak 0.5.
    """
    seed = int.from_bytes(hashlib.sha256(f"{voice}\n{text}".encode()).digest()[:8], "little")
    rng = np.random.default_rng(seed)
    f0_mean, fscale = _voice_params(voice)
    syl_dur = 60.0 / (rate * 1.45) * 0.85  # s per syllable (about 1.45 syllables per English word)
    words = [w for w in re.split(r"\s+", text.strip()) if re.search(r"[A-Za-z]", w)]
    n_syl = max(1, sum(len(_syllables(w)) for w in words))
    pieces: list[np.ndarray] = []
    k = 0
    for wi, word in enumerate(words):
        for onset, nucleus, coda in _syllables(word):
            frac = k / max(1, n_syl - 1)
            f0 = f0_mean * (1.12 - 0.24 * frac) * (1.0 + 0.08 * rng.standard_normal())
            pieces.append(_syllable(onset, nucleus, coda, f0, fscale, syl_dur * rng.uniform(0.8, 1.25), fs, rng))
            k += 1
        gap = 0.22 if re.search(r"[,;:]$", word) else rng.uniform(0.03, 0.09)
        if wi < len(words) - 1:
            pieces.append(np.zeros(int(gap * fs)))
    x = np.concatenate(pieces) if pieces else np.zeros(int(0.1 * fs))
    peak = float(np.abs(x).max())
    return 0.5 * x / peak if peak > 0 else x


def _syllable(onset: str, nucleus: str, coda: str, f0: float, fscale: float, dur: float, fs: int,
              rng: np.random.Generator) -> np.ndarray:
    parts = []
    for ch in onset:
        parts.append(_consonant(ch, f0, fscale, fs, rng, dur))
    n = int(dur * 0.6 * fs)
    formants = np.array(_VOWELS.get(nucleus[0], _VOWELS["a"]), dtype=np.float64) * fscale
    if len(nucleus) > 1:  # a diphthong glides to its second vowel: use the mean
        formants = 0.5 * (formants + np.array(_VOWELS.get(nucleus[-1], _VOWELS["a"])) * fscale)
    parts.append(_voiced(n, f0, formants, fs, rng) * _ramp(n, int(0.02 * fs), int(0.04 * fs)))
    for ch in coda:
        parts.append(_consonant(ch, f0, fscale, fs, rng, dur))
    return np.concatenate(parts)


def _voiced(n: int, f0: float, formants: np.ndarray, fs: int, rng: np.random.Generator,
            level: float = 1.0) -> np.ndarray:
    t = np.arange(n) / fs
    # F0 glides down a little across the syllable, with a slow 5 Hz vibrato-like wobble
    f0_t = f0 * (1.03 - 0.06 * t / max(t[-1], 1e-9)) * (1 + 0.01 * np.sin(2 * np.pi * 5 * t + rng.uniform(0, 6)))
    phase = 2 * np.pi * np.cumsum(f0_t) / fs
    n_harm = int(min(5000.0, 0.45 * fs) // (f0 * 1.1))
    k = np.arange(1, n_harm + 1)
    src = (np.sin(np.outer(phase, k)) / k).sum(axis=1)  # 1/k: glottal roll-off with lip radiation
    from scipy import signal as sps

    y = np.zeros(n)
    for f, bw, g in zip(formants, (90.0, 110.0, 170.0), (1.0, 0.6, 0.3)):
        b, a = _resonator(float(f), bw, fs)
        y += g * sps.lfilter(b, a, src)
    return level * y / max(float(np.abs(y).max()), 1e-12)


def _consonant(ch: str, f0: float, fscale: float, fs: int, rng: np.random.Generator, dur: float) -> np.ndarray:
    if ch in _FRICATIVES:
        n = int(dur * 0.35 * fs)
        lo, hi = _FRICATIVES[ch]
        x = _bandnoise(rng, n, lo, hi, fs)
        x = 0.35 * x / max(float(np.abs(x).max()), 1e-12)
        return x * _ramp(n, int(0.015 * fs), int(0.015 * fs))
    if ch in _PLOSIVES:
        closure = np.zeros(int(0.04 * fs))
        nb = int(0.02 * fs)
        fc = _PLOSIVES[ch]
        burst = _bandnoise(rng, nb, 0.5 * fc, 2.5 * fc, fs)
        burst = 0.5 * burst / max(float(np.abs(burst).max()), 1e-12) * _ramp(nb, int(0.002 * fs), nb // 2)
        return np.concatenate([closure, burst])
    if ch in _SONORANTS:
        n = int(dur * 0.25 * fs)
        x = _voiced(n, f0, np.array([300.0, 1200.0, 2500.0]) * fscale, fs, rng, level=0.4)
        return x * _ramp(n, int(0.01 * fs), int(0.01 * fs))
    return np.zeros(int(0.03 * fs))
