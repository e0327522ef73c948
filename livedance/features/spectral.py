"""Per-hop spectral front end shared by the features and the beat tracker: aubio's phase
vocoder (Hann window), a Slaney mel filterbank, MFCC, chroma and two onset functions."""

from __future__ import annotations

import aubio
import numpy as np

N_MELS = 40
N_MFCC = 20
LOW_BAND_HZ = (0.0, 160.0)  # kick drum (and bass) band for the beat tracker
MID_BAND_HZ = (800.0, 4000.0)  # snare / clap band: the backbeat, above bass, below hats
DB_FLOOR = -100.0
DC_CUTOFF_HZ = 20.0


def _highpass(sample_rate: int, cutoff: float) -> aubio.digital_filter:
    """Second-order Butterworth high-pass (RBJ biquad), run by aubio in C."""
    w0 = 2 * np.pi * cutoff / sample_rate
    alpha = np.sin(w0) / (2 * np.sqrt(0.5))
    c = np.cos(w0)
    a0 = 1 + alpha
    f = aubio.digital_filter(3)
    f.set_biquad((1 + c) / 2 / a0, -(1 + c) / a0, (1 + c) / 2 / a0, -2 * c / a0, (1 - alpha) / a0)
    return f


def window_size(sample_rate: int) -> int:
    """FFT window: about 43 ms (2048 samples at 48 kHz), a power of two."""
    return int(2 ** round(np.log2(sample_rate * 2048 / 48000)))


def chroma_filters(
    sample_rate: int, n_fft: int, fmin: float = 55.0, fmax: float = 5000.0
) -> np.ndarray:
    """(12, n_fft//2+1) pitch-class weights: a Gaussian of 1 semitone width around each
    pitch class, per FFT bin, bins outside [fmin, fmax] ignored, columns sum to 1."""
    freqs = np.arange(n_fft // 2 + 1) * sample_rate / n_fft
    valid = (freqs >= fmin) & (freqs <= fmax)
    midi = 69 + 12 * np.log2(np.maximum(freqs, 1e-6) / 440.0)
    pc = np.arange(12)[:, None]  # pitch class 0 = C
    dist = (midi[None, :] - pc) % 12
    dist = np.minimum(dist, 12 - dist)
    w = np.exp(-0.5 * (dist / 0.5) ** 2) * valid[None, :]
    return (w / np.maximum(w.sum(axis=0, keepdims=True), 1e-12)).astype(np.float32)


class SpectralFrontEnd:
    """Feed one hop at a time; read `mfcc`, `chroma_raw`, `onset` and `onset_low` after."""

    def __init__(self, sample_rate: int, hop: int) -> None:
        self.sample_rate = sample_rate
        self.hop = hop
        self.win = window_size(sample_rate)
        self._pv = aubio.pvoc(self.win, hop)
        self._fb = aubio.filterbank(N_MELS, self.win)
        self._fb.set_mel_coeffs_slaney(float(sample_rate))
        self._mfcc = aubio.mfcc(self.win, N_MELS, N_MFCC, sample_rate)
        self._chroma = chroma_filters(sample_rate, self.win)
        self._low = self._band(LOW_BAND_HZ)
        self._mid = self._band(MID_BAND_HZ)
        self._prev_db = np.full(N_MELS, DB_FLOOR, dtype=np.float32)
        self._prev_low = np.zeros(self._low.stop - self._low.start, dtype=np.float32)
        self._prev_mid = np.zeros(self._mid.stop - self._mid.start, dtype=np.float32)
        self._hpf = _highpass(sample_rate, DC_CUTOFF_HZ)
        self._x = np.zeros(hop, dtype=np.float32)
        self.mfcc = np.zeros(N_MFCC, dtype=np.float32)
        self.chroma_raw = np.zeros(12, dtype=np.float32)
        self.onset = 0.0
        self.onset_low = 0.0
        self.onset_mid = 0.0
        self.rms = 0.0

    def _band(self, hz: tuple[float, float]) -> slice:
        lo = int(hz[0] * self.win / self.sample_rate)
        hi = max(lo + 2, int(hz[1] * self.win / self.sample_rate) + 1)
        return slice(lo, min(hi, self.win // 2 + 1))

    def process(self, hop: np.ndarray) -> None:
        x = self._x
        np.copyto(x, hop)
        x = self._hpf(x)  # DC blocker (a DC offset carries no music)
        self.rms = float(np.sqrt(np.mean(x * x)))
        spec = self._pv(x)
        mel = self._fb(spec)
        db = 10.0 * np.log10(np.maximum(mel * mel, 1e-10), dtype=np.float32)
        np.maximum(db, DB_FLOOR, out=db)
        # librosa-style onset strength: mean positive change of log-mel power.
        self.onset = float(np.maximum(db - self._prev_db, 0.0).mean())
        self._prev_db = db
        self.mfcc[:] = self._mfcc(spec)  # aubio returns the same buffer each call: copy
        power = spec.norm * spec.norm
        self.chroma_raw[:] = self._chroma @ power
        # Band onset functions for the beat tracker: flux of root-compressed magnitude
        # per band (milder than log, so accents count more than ghost notes).
        low = np.sqrt(spec.norm[self._low])
        self.onset_low = float(np.maximum(low - self._prev_low, 0.0).sum())
        self._prev_low = low
        mid = np.sqrt(spec.norm[self._mid])
        self.onset_mid = float(np.maximum(mid - self._prev_mid, 0.0).sum())
        self._prev_mid = mid
