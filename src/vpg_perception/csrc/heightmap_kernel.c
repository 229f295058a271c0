/* The per-pixel loop of vpg_perception.heightmap as one pass of C (module
 * vpg_perception._heightmap_kernel).
 *
 * Why C: the NumPy version needs about twenty array passes per frame; here each pixel is read
 * once. The arithmetic is the NumPy version's, operation for operation in IEEE double (build with
 * -ffp-contract=off so no multiply-add is fused), so both give bit-identical heightmaps; the tests
 * check that on every path. The projector (heightmap.py) computes all per-camera coefficients;
 * this file only applies them.
 *
 * A pixel (v, u) with depth d is kept when lo[v,u] <= d < hi[v,u] (NaN fails both). It lands in
 * cell  trunc(d*row_a + row_b) * n_cols + trunc(d*col_a + col_b); the projector's intervals keep
 * both factors inside the grid, and a guard skips any point outside it regardless.
 * mode NEAREST: the smallest depth per cell wins (an axis-aligned camera looking down, where the
 * nearest point is the highest); mode HIGHEST: the largest z = d*z_a + z_b wins. On a tie the
 * later pixel in row-major order wins, as in the original's stable ascending write.
 * Each cell's height is max((top*h_scale + h_offset) + h_offset2, 0) as float32 and its colour the
 * winning pixel's (black and 0 where no point landed). Coefficient arrays are indexed
 * [v*stride_v + u*stride_u] so that a row or column vector (stride 0) needs no full image.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

enum { MODE_NEAREST = 0, MODE_HIGHEST = 1 };

typedef struct {
    const double *data;
    Py_ssize_t stride_v, stride_u;
} Coefficient;

/* The fast path (float32 depth, axis-aligned camera looking down: the nearest point is the
 * highest), in two loops per image row. The first has no branches, so the compiler vectorises
 * it: each pixel's cell (-1 = not kept) and its key, an unsigned 64-bit integer holding the
 * depth's bits (a positive float32 orders like its bits) above the reversed pixel index. The
 * second keeps the smallest key per cell: the nearest point, and on a tie the later pixel, with
 * one compare and one store per pixel. COL_UNIT / ROW_UNIT say whether a coefficient varies
 * along the row (stride 1) or not (stride 0); callers pass constants, so each case compiles to
 * its own vector loop. */
static inline void nearest_row_keys(const float *depth, const float *lo, const float *hi, const double *col_a,
                                    int col_unit, double col_b, const double *row_a, int row_unit, double row_b,
                                    Py_ssize_t width, Py_ssize_t n_rows, Py_ssize_t n_cols, uint32_t first_pixel,
                                    int32_t *cell_out, uint64_t *key_out) {
    for (Py_ssize_t u = 0; u < width; ++u) {
        const float dv = depth[u];
        const double d = (double)dv;
        double colf = d * col_a[col_unit ? u : 0];
        colf += col_b;
        double rowf = d * row_a[row_unit ? u : 0];
        rowf += row_b;
        const int kept = (dv >= lo[u]) & (dv < hi[u]) & (rowf > -1.0) & (rowf < (double)n_rows) &
                         (colf > -1.0) & (colf < (double)n_cols);
        const double row_safe = kept ? rowf : 0.0, col_safe = kept ? colf : 0.0;
        const int32_t cell = (int32_t)row_safe * (int32_t)n_cols + (int32_t)col_safe;
        cell_out[u] = kept ? cell : -1;
        uint32_t bits;
        memcpy(&bits, &dv, sizeof bits);
        key_out[u] = ((uint64_t)bits << 32) | (uint32_t)(UINT32_MAX - (first_pixel + (uint32_t)u));
    }
}

/* An AVX2 copy next to the baseline one, picked at load time where the CPU has it (GCC and Clang
 * on x86-64 Linux): the row loop then converts and multiplies four depths at a time, not two. */
#if defined(__x86_64__) && defined(__linux__) && (defined(__GNUC__) || defined(__clang__))
#define VECTOR_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define VECTOR_CLONES
#endif

VECTOR_CLONES
static void nearest_float32(const float *depth, const float *lo, const float *hi, const Coefficient *col_a,
                            double col_b, const Coefficient *row_a, double row_b, Py_ssize_t height,
                            Py_ssize_t width, Py_ssize_t n_rows, Py_ssize_t n_cols, int32_t *row_cells,
                            uint64_t *row_keys, uint64_t *top_key) {
    const Py_ssize_t n_cells = n_rows * n_cols;
    for (Py_ssize_t c = 0; c < n_cells; ++c) top_key[c] = UINT64_MAX;
    for (Py_ssize_t v = 0; v < height; ++v) {
        const Py_ssize_t p0 = v * width;
        const double *col_row = col_a->data + v * col_a->stride_v, *row_row = row_a->data + v * row_a->stride_v;
#define ROW_KEYS(COL_UNIT, ROW_UNIT)                                                            \
        nearest_row_keys(depth + p0, lo + p0, hi + p0, col_row, COL_UNIT, col_b, row_row, ROW_UNIT, row_b, \
                         width, n_rows, n_cols, (uint32_t)p0, row_cells, row_keys)
        if (col_a->stride_u && !row_a->stride_u) ROW_KEYS(1, 0);
        else if (!col_a->stride_u && row_a->stride_u) ROW_KEYS(0, 1);
        else if (col_a->stride_u) ROW_KEYS(1, 1);
        else ROW_KEYS(0, 0);
#undef ROW_KEYS
        for (Py_ssize_t u = 0; u < width; ++u) {
            const int32_t cell = row_cells[u];
            if (cell < 0) continue;
            const uint64_t key = row_keys[u];
            top_key[cell] = key < top_key[cell] ? key : top_key[cell];
        }
    }
}

/* The general path (float64 depth, or a camera that is not axis-aligned), also a row at a time:
 * a branch-free loop gives each pixel its cell (-1 = not kept) and its value (the depth where the
 * nearest point wins, else z = d*z_a + z_b), then a sequential loop keeps per cell the smallest
 * depth or the largest z, a later pixel winning a tie. Coefficient rows are contiguous here (the
 * caller spreads a stride-0 one into a row buffer). */
#define GENERAL_ROW(NAME, DEPTH_T, NEAREST)                                                     \
    static inline void NAME(const DEPTH_T *depth, const DEPTH_T *lo, const DEPTH_T *hi,         \
                            const double *col_a, double col_b, const double *row_a, double row_b, \
                            const double *z_a, double z_b, Py_ssize_t width, Py_ssize_t n_rows, \
                            Py_ssize_t n_cols, int32_t *cell_out, double *value_out) {          \
        for (Py_ssize_t u = 0; u < width; ++u) {                                                \
            const DEPTH_T dv = depth[u];                                                        \
            const double d = (double)dv;                                                        \
            double colf = d * col_a[u];                                                         \
            colf += col_b;                                                                      \
            double rowf = d * row_a[u];                                                         \
            rowf += row_b;                                                                      \
            const int kept = (dv >= lo[u]) & (dv < hi[u]) & (rowf > -1.0) & (rowf < (double)n_rows) & \
                             (colf > -1.0) & (colf < (double)n_cols);                           \
            const double row_safe = kept ? rowf : 0.0, col_safe = kept ? colf : 0.0;            \
            const int32_t cell = (int32_t)row_safe * (int32_t)n_cols + (int32_t)col_safe;      \
            cell_out[u] = kept ? cell : -1;                                                     \
            double value = d;                                                                   \
            if (!(NEAREST)) {                                                                   \
                value = d * z_a[u];                                                             \
                value += z_b;                                                                   \
            }                                                                                   \
            value_out[u] = value;                                                               \
        }                                                                                       \
    }
GENERAL_ROW(nearest_row_f32, float, 1)
GENERAL_ROW(highest_row_f32, float, 0)
GENERAL_ROW(nearest_row_f64, double, 1)
GENERAL_ROW(highest_row_f64, double, 0)

/* A coefficient's row v as a contiguous run of width values: in place, or spread into scratch. */
static inline const double *coefficient_row(const Coefficient *c, Py_ssize_t v, Py_ssize_t width, double *scratch) {
    const double *row = c->data + v * c->stride_v;
    if (c->stride_u == 1) return row;
    for (Py_ssize_t u = 0; u < width; ++u) scratch[u] = row[0];
    return scratch;
}

typedef struct {
    const void *depth, *lo, *hi;
    int depth_is_double, nearest;
    Coefficient col_a, row_a, z_a;
    double col_b, row_b, z_b;
    Py_ssize_t height, width, n_rows, n_cols;
} Frame;

VECTOR_CLONES
static void general_reduce(const Frame *f, int32_t *row_cells, double *row_values, double *scratch,
                           double *top, int64_t *winner) {
    const Py_ssize_t width = f->width;
    const double start = f->nearest ? INFINITY : -INFINITY;
    for (Py_ssize_t c = 0; c < f->n_rows * f->n_cols; ++c) { top[c] = start; winner[c] = -1; }
    for (Py_ssize_t v = 0; v < f->height; ++v) {
        const Py_ssize_t p0 = v * width;
        const double *col_a = coefficient_row(&f->col_a, v, width, scratch);
        const double *row_a = coefficient_row(&f->row_a, v, width, scratch + width);
        const double *z_a = coefficient_row(&f->z_a, v, width, scratch + 2 * width);
#define ROW(FN, T) FN((const T *)f->depth + p0, (const T *)f->lo + p0, (const T *)f->hi + p0, col_a, f->col_b, \
                      row_a, f->row_b, z_a, f->z_b, width, f->n_rows, f->n_cols, row_cells, row_values)
        if (f->depth_is_double) {
            if (f->nearest) ROW(nearest_row_f64, double); else ROW(highest_row_f64, double);
        } else {
            if (f->nearest) ROW(nearest_row_f32, float); else ROW(highest_row_f32, float);
        }
#undef ROW
        for (Py_ssize_t u = 0; u < width; ++u) {
            const int32_t cell = row_cells[u];
            if (cell < 0) continue;
            const double value = row_values[u];
            const int wins = f->nearest ? value <= top[cell] : value >= top[cell];
            top[cell] = wins ? value : top[cell];
            winner[cell] = wins ? p0 + u : winner[cell];
        }
    }
}

/* One cell's colour and height from its winning value (depth or z) and pixel (-1: none). */
typedef struct {
    const uint8_t *rgb;
    uint8_t *color;
    float *height;
    double h_scale, h_offset, h_offset2;
} Finish;

static inline void finish_cell(Py_ssize_t c, double value, int64_t pixel, const Finish *f) {
    const int seen = pixel >= 0;
    const uint8_t *src = f->rgb + 3 * (seen ? pixel : 0);
    f->color[3 * c] = seen ? src[0] : 0;
    f->color[3 * c + 1] = seen ? src[1] : 0;
    f->color[3 * c + 2] = seen ? src[2] : 0;
    double h = value * f->h_scale;
    h += f->h_offset;
    h += f->h_offset2;
    /* fmax, not a compare: about half the cells of a table seen from above clip, at random, and a
     * branch there mispredicts; unseen cells (+-inf or NaN) clip to 0 too. */
    f->height[c] = (float)fmax(h, 0.0);
}

static PyObject *project(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer depth_buf, lo_buf, hi_buf, rgb_buf, col_buf, row_buf, z_buf, top_buf, winner_buf,
        color_out, height_out;
    Py_ssize_t height, width, n_rows, n_cols, col_sv, col_su, row_sv, row_su, z_sv, z_su;
    int depth_is_double, mode;
    double col_b, row_b, z_b, h_scale, h_offset, h_offset2;
    if (!PyArg_ParseTuple(args, "y*y*y*y*pnn" "y*nnd" "y*nnd" "y*nnd" "nni" "ddd" "w*w*w*w*",
                          &depth_buf, &lo_buf, &hi_buf, &rgb_buf, &depth_is_double, &height, &width,
                          &col_buf, &col_sv, &col_su, &col_b, &row_buf, &row_sv, &row_su, &row_b,
                          &z_buf, &z_sv, &z_su, &z_b, &n_rows, &n_cols, &mode,
                          &h_scale, &h_offset, &h_offset2,
                          &top_buf, &winner_buf, &color_out, &height_out))
        return NULL;
    Py_buffer *all[] = {&depth_buf, &lo_buf, &hi_buf, &rgb_buf, &col_buf, &row_buf, &z_buf,
                        &top_buf, &winner_buf, &color_out, &height_out};
    PyObject *result = NULL;
    int32_t *row_cells = NULL;
    void *row_buffer = NULL;
    const Py_ssize_t n_pixels = height * width, n_cells = n_rows * n_cols;
    const Py_ssize_t depth_size = depth_is_double ? (Py_ssize_t)sizeof(double) : (Py_ssize_t)sizeof(float);
    if (height < 1 || width < 1 || n_rows < 1 || n_cols < 1 || depth_buf.len != n_pixels * depth_size ||
        lo_buf.len != depth_buf.len || hi_buf.len != depth_buf.len || rgb_buf.len != 3 * n_pixels ||
        top_buf.len != n_cells * (Py_ssize_t)sizeof(double) ||
        winner_buf.len != n_cells * (Py_ssize_t)sizeof(int64_t) || color_out.len != 3 * n_cells ||
        height_out.len != n_cells * (Py_ssize_t)sizeof(float) || (mode != MODE_NEAREST && mode != MODE_HIGHEST)) {
        PyErr_SetString(PyExc_ValueError, "heightmap kernel: buffer sizes do not match the image and grid");
        goto done;
    }
    /* The largest index each coefficient array is read at must lie inside it. */
    const struct { Py_buffer *buffer; Py_ssize_t sv, su; } coefficients[] = {
        {&col_buf, col_sv, col_su}, {&row_buf, row_sv, row_su}, {&z_buf, z_sv, z_su}};
    for (int i = 0; i < 3; ++i) {
        const Py_ssize_t last = (height - 1) * coefficients[i].sv + (width - 1) * coefficients[i].su;
        if (coefficients[i].sv < 0 || coefficients[i].su < 0 ||
            (last + 1) * (Py_ssize_t)sizeof(double) > coefficients[i].buffer->len) {
            PyErr_SetString(PyExc_ValueError, "heightmap kernel: coefficient strides run past their array");
            goto done;
        }
    }
    const Coefficient col_a = {col_buf.buf, col_sv, col_su}, row_a = {row_buf.buf, row_sv, row_su},
                      z_a = {z_buf.buf, z_sv, z_su};
    double *top = (double *)top_buf.buf;
    int64_t *winner = (int64_t *)winner_buf.buf;
    if (n_cells > INT32_MAX || col_su > 1 || row_su > 1 || z_su > 1) {
        PyErr_SetString(PyExc_ValueError, "heightmap kernel: more than 2**31 cells, or a coefficient stride "
                                          "along image rows other than 0 or 1");
        goto done;
    }
    const int fast = mode == MODE_NEAREST && !depth_is_double && n_pixels <= (Py_ssize_t)UINT32_MAX;
    /* Row buffers: cells, and keys (fast path) or values and three spread coefficient rows. */
    row_cells = PyMem_Malloc((size_t)width * sizeof *row_cells);
    row_buffer = PyMem_Malloc((size_t)width * (fast ? sizeof(uint64_t) : 4 * sizeof(double)));
    if (row_cells == NULL || row_buffer == NULL) {
        PyErr_NoMemory();
        goto done;
    }

    const Finish finish = {rgb_buf.buf, color_out.buf, height_out.buf, h_scale, h_offset, h_offset2};
    Py_BEGIN_ALLOW_THREADS
    if (fast) {
        /* The keys go in the winner buffer (uint64 may alias int64), then become pixel and depth. */
        uint64_t *top_key = (uint64_t *)winner_buf.buf;
        nearest_float32(depth_buf.buf, lo_buf.buf, hi_buf.buf, &col_a, col_b, &row_a, row_b, height, width,
                        n_rows, n_cols, row_cells, (uint64_t *)row_buffer, top_key);
        for (Py_ssize_t c = 0; c < n_cells; ++c) {
            const uint64_t key = top_key[c];
            const uint32_t bits = (uint32_t)(key >> 32);
            float nearest;  /* NaN where unseen, which the height's clip turns into 0 */
            memcpy(&nearest, &bits, sizeof nearest);
            finish_cell(c, (double)nearest, key == UINT64_MAX ? -1 : (int64_t)(UINT32_MAX - (uint32_t)key),
                        &finish);
        }
    } else {
        const Frame frame = {depth_buf.buf, lo_buf.buf, hi_buf.buf, depth_is_double, mode == MODE_NEAREST,
                             col_a, row_a, z_a, col_b, row_b, z_b, height, width, n_rows, n_cols};
        double *row_values = row_buffer;
        general_reduce(&frame, row_cells, row_values, row_values + width, top, winner);
        for (Py_ssize_t c = 0; c < n_cells; ++c) finish_cell(c, top[c], winner[c], &finish);
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyMem_Free(row_cells);
    PyMem_Free(row_buffer);
    for (size_t i = 0; i < sizeof(all) / sizeof(all[0]); ++i) PyBuffer_Release(all[i]);
    return result;
}

static PyMethodDef methods[] = {
    {"project", project, METH_VARARGS,
     "project(depth, lo, hi, rgb, depth_is_double, height, width, col_a, col_sv, col_su, col_b, "
     "row_a, row_sv, row_su, row_b, z_a, z_sv, z_su, z_b, n_rows, n_cols, mode, h_scale, h_offset, "
     "h_offset2, top, winner, color_out, height_out): one frame's heightmap into color_out and "
     "height_out; see heightmap_kernel.c."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_heightmap_kernel",
                                    "Per-pixel loop of vpg_perception.heightmap in C.", -1, methods,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__heightmap_kernel(void) {
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    if (PyModule_AddIntConstant(m, "NEAREST", MODE_NEAREST) || PyModule_AddIntConstant(m, "HIGHEST", MODE_HIGHEST)) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
