/* The front of loc/srp_phat.py's srp_phat() for a few frames (a live run's batch of 1): weighted_phat (the
 * whitened, weighted spectra of the band), cross_spectra (each pair's cross-spectrum and magnitude), the
 * CrossSpectrumSmoother's recursive average and diffuse.py's remove_diffuse, frame by frame, with numpy's
 * float32 operations in numpy's order, so the same bits.  numpy's maximum, minimum and clip propagate NaN; a
 * weight below 1e-6 (NaN too) counts for nothing.  Built with -ffp-contract=off (blocks/_native.c).
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

/* no-trapping-math for this file, and setup.py's -fno-math-errno: its loops may then be vectorized (sqrt and
 * division computed for every lane, no errno check after each sqrt); the values, and so the bits, are IEEE's */
#pragma GCC optimize("no-trapping-math")

static inline float np_max_c(float x, float c) { return (x < c) ? c : x; }   /* np.maximum(x, c), c not NaN */
static inline float np_clip01(float w) { return (w < 0.0f) ? 0.0f : (w > 1.0f) ? 1.0f : w; }

/* weighted_phat of one microphone's band: re, im from the interleaved x, times w / (|X| + eps) (w NULL: 1) */
static void whiten(const float *restrict x, const float *restrict w, int64_t kb, float eps, float *restrict re,
                   float *restrict im)
{
    if (w) {
        for (int64_t j = 0; j < kb; j++) {
            const float r = x[2 * j], i = x[2 * j + 1];
            const float rr = r * r, ii = i * i;
            const float scale = (1.0f / (sqrtf(rr + ii) + eps)) * ((w[j] >= 1e-6f) ? w[j] : 0.0f);
            re[j] = r * scale;
            im[j] = i * scale;
        }
    } else {
        for (int64_t j = 0; j < kb; j++) {
            const float r = x[2 * j], i = x[2 * j + 1];
            const float rr = r * r, ii = i * i;
            const float scale = 1.0f / (sqrtf(rr + ii) + eps);
            re[j] = r * scale;
            im[j] = i * scale;
        }
    }
}

/* cross_spectra of one pair: same = aj ai + bj bi, cross = aj bi - bj ai, magnitude sqrt(cr cr + ci ci) */
static void pair(const float *restrict ai, const float *restrict bi, const float *restrict aj,
                 const float *restrict bj, int64_t kb, float *restrict cr, float *restrict ci, float *restrict mag)
{
    for (int64_t j = 0; j < kb; j++) {
        const float s1 = aj[j] * ai[j], s2 = bj[j] * bi[j];
        const float re = s1 + s2;
        const float c1 = aj[j] * bi[j], c2 = bj[j] * ai[j];
        const float im = c1 - c2;
        const float r2 = re * re, i2 = im * im;
        cr[j] = re;
        ci[j] = im;
        mag[j] = sqrtf(r2 + i2);
    }
}

/* the smoother on one row: c b + previous a; the result is the next frame's previous */
static void smooth(float *restrict c, float *restrict prev, int64_t kb, float a, float b)
{
    for (int64_t j = 0; j < kb; j++) {
        const float cb = c[j] * b, pa = prev[j] * a;
        const float v = cb + pa;
        c[j] = v;
        prev[j] = v;
    }
}

/* remove_diffuse on one pair's row: the direct part gamma - (1 - w) Gamma, on the magnitude scale */
static void direct_part(float *restrict cr, float *restrict ci, float *restrict mag, const float *restrict g,
                        int64_t kb, float eps_d)
{
    for (int64_t j = 0; j < kb; j++) {
        const float gj = g[j], mg = mag[j];
        const float inv = 1.0f / np_max_c(mg, eps_d);
        const float ar = cr[j] * inv - gj, ai = ci[j] * inv;
        const float a2 = ar * ar + ai * ai;
        const float gar = gj * ar;
        const float one_gg = 1.0f - gj * gj;
        const float t1 = gar * gar, t2 = one_gg * a2;
        const float d = sqrtf(t1 + t2);
        const float w = np_clip01(a2 / np_max_c(d - gar, eps_d));
        const float wg = w * gj;
        cr[j] = (ar + wg) * mg;
        ci[j] = ai * mg;
        mag[j] = mg * w;
    }
}

/* spectra: (t, m, k) complex64 as interleaved floats; weights: (t, m, k) float32 or NULL (plain PHAT); the band
 * is bins [b0, b0 + kb); pairs: (p, 2) microphone indices; eps: srp_phat.EPS as float32;
 * state: (3, p, kb) the smoother's last frame, updated, or NULL (no smoothing); a, b: the smoother's alpha and
 * 1 - alpha as float32; gamma: (p, kb) the diffuse coherence or NULL (no removal); eps_d: diffuse.EPS;
 * cross: (3, p, t, kb) out, the real parts, imaginary parts and magnitudes.  Returns 0, or -1 (no memory). */
int flowears_srp_front(const float *spectra, const float *weights, int64_t t, int64_t m, int64_t k, int64_t b0,
                       int64_t kb, const int64_t *pairs, int64_t p, float eps, float *state, float a, float b,
                       const float *gamma, float eps_d, float *cross)
{
    float *yr = malloc(sizeof(float) * (size_t)(2 * m * kb));
    if (!yr)
        return -1;
    float *yi = yr + m * kb;
    const int64_t plane = p * t * kb;                        /* one of the three (p, t, kb) arrays */
    for (int64_t f = 0; f < t; f++) {
        for (int64_t i = 0; i < m; i++)
            whiten(spectra + 2 * ((f * m + i) * k + b0), weights ? weights + (f * m + i) * k + b0 : NULL, kb, eps,
                   yr + i * kb, yi + i * kb);
        for (int64_t q = 0; q < p; q++) {
            const int64_t i = pairs[2 * q], j = pairs[2 * q + 1];
            float *cr = cross + q * t * kb + f * kb, *ci = cr + plane, *mag = ci + plane;
            pair(yr + i * kb, yi + i * kb, yr + j * kb, yi + j * kb, kb, cr, ci, mag);
            if (state) {
                smooth(cr, state + q * kb, kb, a, b);
                smooth(ci, state + (p + q) * kb, kb, a, b);
                smooth(mag, state + (2 * p + q) * kb, kb, a, b);
            }
            if (gamma)
                direct_part(cr, ci, mag, gamma + q * kb, kb, eps_d);
        }
    }
    free(yr);
    return 0;
}
