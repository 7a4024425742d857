/* Native twins of two hot torch paths, for closing, interpenetration and collision tests.
 * Built on first use by fingan/objects/native.py with the system C compiler and loaded through
 * ctypes; eager torch is the fallback wherever they are missing.
 *
 * 1. fingan_trilinear_distance_{f32,f64}: sdf.py's `_trilinear_distance` (same operations in the
 *    same order, no fused multiply-adds).
 * 2. fingan_grouped_min_f32: close.py's `_Sweep._grouped_min`, fused: per row, pose the link's
 *    sample-group centres, skip groups whose bounding sphere stays farther than `stop`, and take
 *    the minimum distance over the samples of the others.
 * 3. fingan_posed_min_f32: close.py's `_Sweep.clearance_subset`: the minimum distance of a few
 *    posed samples per row.
 * 4. fingan_subcell_shares_f32: interpenetration.py's sub-cell overlap shares of the cells the
 *    object's surface crosses.
 *
 * Grid arguments: values (N,) node distances, C order; meta (7,) = origin (3), 1 / pitch, last
 * node index per axis (nx - 1, ny - 1, nz - 1); strides (3,) flat-index strides.  Points outside
 * the grid box are clamped onto it and get the distance to the box added; non-finite points give
 * NaN or inf without reading outside the grid (fmin/fmax drop NaN).
 */
#include <math.h>
#include <pthread.h>
#include <stdint.h>

/* ---------------------------------------------------------------- threads */
typedef void (*range_fn)(void *ctx, int64_t lo, int64_t hi);
typedef struct { range_fn fn; void *ctx; int64_t lo, hi; } chunk_t;

static void *run_chunk(void *arg) {
    chunk_t *c = (chunk_t *)arg;
    c->fn(c->ctx, c->lo, c->hi);
    return 0;
}

/* fn over [0, n) split across `threads` threads (this one included), from `min_chunk` items per
 * thread; a thread that cannot be started has its range done here.  Returns how many failed. */
static int parallel_for(range_fn fn, void *ctx, int64_t n, int threads, int64_t min_chunk) {
    enum { MAX_THREADS = 64 };
    if (threads < 1) threads = 1;
    if (threads > MAX_THREADS) threads = MAX_THREADS;
    if (min_chunk < 1) min_chunk = 1;
    if (n / min_chunk < threads) threads = (int)(n / min_chunk > 0 ? n / min_chunk : 1);
    chunk_t chunks[MAX_THREADS];
    pthread_t tid[MAX_THREADS];
    int started[MAX_THREADS] = {0}, failed = 0;
    for (int t = 0; t < threads; t++) {
        chunk_t c = {fn, ctx, n * t / threads, n * (t + 1) / threads};
        chunks[t] = c;
    }
    for (int t = 1; t < threads; t++) started[t] = pthread_create(&tid[t], 0, run_chunk, &chunks[t]) == 0;
    run_chunk(&chunks[0]);
    for (int t = 1; t < threads; t++) {
        if (started[t]) pthread_join(tid[t], 0);
        else { run_chunk(&chunks[t]); failed++; }
    }
    return failed;
}

/* ---------------------------------------------------------------- trilinear lookup */
#define DEFINE_LOOKUP(SUF, T, FLOOR, FMIN, FMAX, SQRT)                                        \
    static inline T lookup_##SUF(const T *values, const T *meta, const int64_t *strides,        \
                                 T px, T py, T pz) {                                           \
        const T ip = meta[3], lx = meta[4], ly = meta[5], lz = meta[6]; /* last node index */   \
        const T mx = FMAX(lx - (T)1, (T)0), my = FMAX(ly - (T)1, (T)0), mz = FMAX(lz - (T)1, (T)0); \
        const int64_t sx = strides[0], sy = strides[1], sz = strides[2];                      \
        T ux = (px - meta[0]) * ip, uy = (py - meta[1]) * ip, uz = (pz - meta[2]) * ip;        \
        T cx = FMIN(FMAX(ux, (T)0), lx), cy = FMIN(FMAX(uy, (T)0), ly), cz = FMIN(FMAX(uz, (T)0), lz); \
        T ix = FMIN(FLOOR(cx), mx), iy = FMIN(FLOOR(cy), my), iz = FMIN(FLOOR(cz), mz);        \
        T fx = cx - ix, fy = cy - iy, fz = cz - iz;                                           \
        T gx = (T)1 - fx, gy = (T)1 - fy, gz = (T)1 - fz;                                     \
        const T *v = values + ((int64_t)ix * sx + (int64_t)iy * sy + (int64_t)iz * sz);       \
        T c00 = v[0] * gz + v[sz] * fz;                                                       \
        T c01 = v[sy] * gz + v[sy + sz] * fz;                                                 \
        T c10 = v[sx] * gz + v[sx + sz] * fz;                                                 \
        T c11 = v[sx + sy] * gz + v[sx + sy + sz] * fz;                                       \
        T inside = (c00 * gy + c01 * fy) * gx + (c10 * gy + c11 * fy) * fx;                   \
        T dx = (ux - cx) / ip, dy = (uy - cy) / ip, dz = (uz - cz) / ip;                      \
        return inside + SQRT(dx * dx + dy * dy + dz * dz);                                    \
    }                                                                                         \
                                                                                              \
    typedef struct { const T *pts; const T *values; const T *meta; const int64_t *strides; T *out; } dist_##SUF; \
                                                                                              \
    static void dist_range_##SUF(void *ctx, int64_t lo, int64_t hi) {                         \
        const dist_##SUF *c = (const dist_##SUF *)ctx;                                        \
        for (int64_t i = lo; i < hi; i++) {                                                   \
            const T *p = c->pts + 3 * i;                                                      \
            c->out[i] = lookup_##SUF(c->values, c->meta, c->strides, p[0], p[1], p[2]);       \
        }                                                                                     \
    }                                                                                         \
                                                                                              \
    int fingan_trilinear_distance_##SUF(const T *pts, int64_t n, const T *values, const T *meta, \
                                        const int64_t *strides, T *out, int threads, int64_t min_chunk) { \
        dist_##SUF ctx = {pts, values, meta, strides, out};                                   \
        return parallel_for(dist_range_##SUF, &ctx, n, threads, min_chunk);                   \
    }

DEFINE_LOOKUP(f32, float, floorf, fminf, fmaxf, sqrtf)
DEFINE_LOOKUP(f64, double, floor, fmin, fmax, sqrt)

/* ---------------------------------------------------------------- posing */
/* p (3,) link frame -> (x, y, z) world through T (4, 4) row-major world <- link. */
static inline void pose_point(const float *T, const float *p, float *x, float *y, float *z) {
    *x = T[0] * p[0] + T[1] * p[1] + T[2] * p[2] + T[3];
    *y = T[4] * p[0] + T[5] * p[1] + T[6] * p[2] + T[7];
    *z = T[8] * p[0] + T[9] * p[1] + T[10] * p[2] + T[11];
}

/* ---------------------------------------------------------------- grouped clearance */
/* Row s: frame (4, 4) world <- link, finger[s] selects the link's groups: centres (G, 3),
 * radii (G,) (-inf = padding), points (G, M, 3) of which the first counts[g] are real.
 * out[s] = min over groups of: (centre distance - radius) when that exceeds stop, else the
 * minimum distance of the group's samples; exact wherever it is <= stop. */
typedef struct {
    const float *frames; const int64_t *finger; const float *centres; const float *radii;
    const float *points; const int64_t *counts; int64_t G, M;
    const float *values; const float *meta; const int64_t *strides; float stop; float *out;
} grouped_t;

static void grouped_range(void *ctx, int64_t lo, int64_t hi) {
    const grouped_t *c = (const grouped_t *)ctx;
    for (int64_t s = lo; s < hi; s++) {
        const float *T = c->frames + 16 * s;
        const int64_t f = c->finger[s];
        const float *cen = c->centres + 3 * c->G * f, *rad = c->radii + c->G * f;
        const int64_t *cnt = c->counts + c->G * f;
        float best = INFINITY;
        for (int64_t g = 0; g < c->G; g++) {
            if (!(rad[g] > -INFINITY)) continue;  /* padding */
            float x, y, z;
            pose_point(T, cen + 3 * g, &x, &y, &z);
            float bound = lookup_f32(c->values, c->meta, c->strides, x, y, z) - rad[g];
            if (bound > c->stop) {
                if (bound < best) best = bound;
                continue;
            }
            const float *p = c->points + 3 * c->M * (c->G * f + g);
            for (int64_t m = 0; m < cnt[g]; m++, p += 3) {
                pose_point(T, p, &x, &y, &z);
                float d = lookup_f32(c->values, c->meta, c->strides, x, y, z);
                if (d < best) best = d;
            }
        }
        c->out[s] = best;
    }
}

int fingan_grouped_min_f32(const float *frames, const int64_t *finger, int64_t S, const float *centres,
                           const float *radii, const float *points, const int64_t *counts, int64_t G,
                           int64_t M, const float *values, const float *meta, const int64_t *strides,
                           float stop, float *out, int threads, int64_t min_rows) {
    grouped_t ctx = {frames, finger, centres, radii, points, counts, G, M, values, meta, strides, stop, out};
    return parallel_for(grouped_range, &ctx, S, threads, min_rows);
}

/* ---------------------------------------------------------------- posed minimum */
/* Row s: the minimum distance of k points given in link coordinates, point j posed by frame_a[s]
 * when use_a[s, j] else by frame_b[s] (the proximal or the distal link of a finger). */
typedef struct {
    const float *frame_a; const float *frame_b; const float *local; const uint8_t *use_a; int64_t k;
    const float *values; const float *meta; const int64_t *strides; float *out;
} posed_t;

static void posed_range(void *ctx, int64_t lo, int64_t hi) {
    const posed_t *c = (const posed_t *)ctx;
    for (int64_t s = lo; s < hi; s++) {
        float best = INFINITY;
        for (int64_t j = 0; j < c->k; j++) {
            const float *T = (c->use_a[s * c->k + j] ? c->frame_a : c->frame_b) + 16 * s;
            float x, y, z;
            pose_point(T, c->local + 3 * (s * c->k + j), &x, &y, &z);
            float d = lookup_f32(c->values, c->meta, c->strides, x, y, z);
            if (d < best) best = d;
        }
        c->out[s] = best;
    }
}

int fingan_posed_min_f32(const float *frame_a, const float *frame_b, const float *local, const uint8_t *use_a,
                         int64_t S, int64_t k, const float *values, const float *meta, const int64_t *strides,
                         float *out, int threads, int64_t min_rows) {
    posed_t ctx = {frame_a, frame_b, local, use_a, k, values, meta, strides, out};
    return parallel_for(posed_range, &ctx, S, threads, min_rows);
}

/* ---------------------------------------------------------------- sub-cell overlap shares */
/* interpenetration.py's crossing cells: cell i (world centre, link rotation (3, 3) row-major,
 * object distance at the centre d[i], link distances at its n_sub sub-cell centres) and the
 * sub-cell offsets (link frame) with their lengths.  A sub-cell can hold link and object only
 * when dl < a/2 and d - reach < a/2 (1-Lipschitz); there its share of both is
 * clamp(min(-dl, a/2) - max(ds, -a/2), 0, a) / a with ds the object distance at the sub-cell
 * centre; elsewhere 0.  out (n, n_sub). */
typedef struct {
    const float *centre; const float *rot; const float *d; const float *dl; const float *offset;
    const float *reach; int64_t n_sub; float a;
    const float *values; const float *meta; const int64_t *strides; float *out;
} shares_t;

static void shares_range(void *ctx, int64_t lo, int64_t hi) {
    const shares_t *c = (const shares_t *)ctx;
    const float half = c->a / 2;
    for (int64_t i = lo; i < hi; i++) {
        const float *R = c->rot + 9 * i, *q = c->centre + 3 * i;
        for (int64_t j = 0; j < c->n_sub; j++) {
            float dl = c->dl[i * c->n_sub + j], share = 0.0f;
            if (dl < half && c->d[i] - c->reach[j] < half) {
                const float *o = c->offset + 3 * j;
                float x = q[0] + (R[0] * o[0] + R[1] * o[1] + R[2] * o[2]);
                float y = q[1] + (R[3] * o[0] + R[4] * o[1] + R[5] * o[2]);
                float z = q[2] + (R[6] * o[0] + R[7] * o[1] + R[8] * o[2]);
                float ds = lookup_f32(c->values, c->meta, c->strides, x, y, z);
                float top = -dl < half ? -dl : half, bottom = ds > -half ? ds : -half;
                share = top - bottom;
                share = share < 0.0f ? 0.0f : (share > c->a ? c->a : share);
                share /= c->a;
            }
            c->out[i * c->n_sub + j] = share;
        }
    }
}

int fingan_subcell_shares_f32(const float *centre, const float *rot, const float *d, const float *dl,
                              int64_t n, const float *offset, const float *reach, int64_t n_sub, float a,
                              const float *values, const float *meta, const int64_t *strides, float *out,
                              int threads, int64_t min_rows) {
    shares_t ctx = {centre, rot, d, dl, offset, reach, n_sub, a, values, meta, strides, out};
    return parallel_for(shares_range, &ctx, n, threads, min_rows);
}
