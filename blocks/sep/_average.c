/* sep/postfilter.py's Hann average over bins: scipy.ndimage.convolve1d(x, h, axis=-1, mode="mirror") for a
 * symmetric h of odd length, with ndimage's double-precision operations in its order (the centre tap, then
 * each pair of mirror-image taps from the outermost in), so the same bits, without importing scipy.ndimage
 * (a fifth of a second) or numpy's 3 calls per tap.  Built with -ffp-contract=off (blocks/_native.c).
 */
#include <stdint.h>
#include <stdlib.h>

/* x, out: (rows, k) float32; h: (2 half + 1,) float32 symmetric; half < k.  Returns 0, or -1 without memory. */
int flowears_symmetric_average(const float *x, int64_t rows, int64_t k, const float *h, int64_t half, float *out)
{
    double *line = (double *)malloc(sizeof(double) * (size_t)(k + 2 * half));
    if (!line) return -1;
    for (int64_t r = 0; r < rows; r++) {
        const float *xr = x + r * k;
        double *c = line + half;              /* the line with its mirrored ends (numpy's "reflect") */
        for (int64_t i = 0; i < k; i++) c[i] = xr[i];
        for (int64_t j = 1; j <= half; j++) {
            c[-j] = xr[j];
            c[k - 1 + j] = xr[k - 1 - j];
        }
        for (int64_t i = 0; i < k; i++) {
            double acc = c[i] * (double)h[half];
            for (int64_t j = half; j > 0; j--) acc += (c[i - j] + c[i + j]) * (double)h[half - j];
            out[r * k + i] = (float)acc;
        }
    }
    free(line);
    return 0;
}
