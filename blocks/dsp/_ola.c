/* dsp/transforms.py's overlap_add with the synthesis window (Istft.process: parts *= syn, then overlap_add), with
 * numpy's float32 operations in its order, so the same bits: the output hops start from the carried partial
 * sums (or +0), and each frame's windowed segment i is added from i = k-1 down to 0, as the numpy code does.
 * Built with -ffp-contract=off (blocks/_native.c).
 */
#include <stdint.h>

/* parts: (T * C, n) float32 frames (rows NULL), or (nparts, n) the frames of the flat rows frame * C + channel;
 * syn: (n,) synthesis window; carry: (C, n - h); out: (C, T + k - 1, h), k = n / h, filled here. */
int flowears_overlap_add(const float *parts, const int64_t *rows, int64_t nparts, const float *syn,
                         const float *carry, int64_t c, int64_t t, int64_t n, int64_t h, float *out)
{
    const int64_t k = n / h, len = t + k - 1;
    for (int64_t ch = 0; ch < c; ch++)
        for (int64_t s = 0; s < len; s++) {
            float *dst = out + (ch * len + s) * h;
            if (s < k - 1)
                for (int64_t j = 0; j < h; j++) dst[j] = carry[ch * (n - h) + s * h + j];
            else
                for (int64_t j = 0; j < h; j++) dst[j] = 0.0f;
        }
    const int64_t count = rows ? nparts : t * c;
    for (int64_t i = k - 1; i >= 0; i--)
        for (int64_t p = 0; p < count; p++) {
            const int64_t flat = rows ? rows[p] : p, f = flat / c, ch = flat % c;
            const float *seg = parts + p * n + i * h, *w = syn + i * h;
            float *dst = out + (ch * len + f + i) * h;
            for (int64_t j = 0; j < h; j++) {
                const float x = seg[j] * w[j];
                dst[j] += x;
            }
        }
    return 0;
}
