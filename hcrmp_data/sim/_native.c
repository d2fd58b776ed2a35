/* The env's per-step kernels in C: what an env step spends in the interpreter besides SUMO itself.
 *
 * Each function is the C twin of a plain-Python one that stays the reference (and the fallback when the
 * package was built without a C compiler); tests hold the two equal bit for bit. Built with
 * -ffp-contract=off (no fused multiply-add): every result is rounded exactly as the Python expression
 * rounds it, operation by operation, with the same libm cos/sin that Python's math module calls.
 *
 * Sight lines (geometry.visible_targets_py, and inside agents_view): which of the ~2K nearest boxes the
 * driver's eye sees past the other nearby boxes. The answer is defined by geometry.visible_mask (numpy);
 * these kernels reach it by the plain-Python kernel's separating-axis margins (geometry._sees_target),
 * each compared against +-slack. Where a margin lies within the slack, two roundings of the same
 * geometry could disagree, so the kernel returns None and the caller asks visible_mask itself: the
 * answer is always visible_mask's, whichever kernel ran.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>

typedef struct {
    double rx, ry;     /* centre from the eye */
    double hl, hw;     /* half sizes (a target's sight points use these) */
    double a, w;       /* half sizes shrunk (an occluder's test uses these) */
    double c, s;       /* cos, sin of the heading (rotated boxes only) */
    double eox, eoy;   /* the eye in the box's frame (rotated boxes only) */
    double near, far;  /* distance of the bounding circle's nearest and farthest points from the eye */
    int rotated;
} Box;

enum { CLEAR = 0, BLOCKED = 1, TOO_CLOSE = 2 };

/* Does box o hide the point (px, py) (the eye at the origin)? The margins of geometry._sees_target. */
static int blocks(const Box *o, double px, double py, double slack) {
    double s1, s2, s3;
    if (!o->rotated) {
        double apx = fabs(px), apy = fabs(py);
        s3 = o->a * apy + o->w * apx - fabs(px * o->ry - py * o->rx);
        if (s3 < -slack) return CLEAR;
        s1 = (o->a + o->a) + apx - fabs(px - (o->rx + o->rx));
        if (s1 < -slack) return CLEAR;
        s2 = (o->w + o->w) + apy - fabs(py - (o->ry + o->ry));
    } else {
        double hx = 0.5 * (px * o->c + py * o->s);
        double hy = 0.5 * (py * o->c - px * o->s);
        double mx = o->eox + hx, my = o->eoy + hy;
        s3 = o->a * fabs(hy) + o->w * fabs(hx) - fabs(mx * hy - my * hx);
        if (s3 < -slack) return CLEAR;
        s1 = o->a + fabs(hx) - fabs(mx);
        if (s1 < -slack) return CLEAR;
        s2 = o->w + fabs(hy) - fabs(my);
    }
    if (s2 < -slack) return CLEAR;
    if (s1 > slack && s2 > slack && s3 > slack) return BLOCKED;
    return TOO_CLOSE;
}

/* Whether any of the target's centre and corners is in clear view: 1 yes, 0 no, -1 too close to call. */
static int sees(const Box *boxes, Py_ssize_t n, Py_ssize_t t, Py_ssize_t *occ, double slack) {
    const Box *b = &boxes[t];
    Py_ssize_t m = 0;
    for (Py_ssize_t j = 0; j < n; j++)  /* boxes wholly beyond the target's far side cannot hide it */
        if (j != t && boxes[j].near <= b->far) occ[m++] = j;
    if (m == 0) return 1;
    double px[5], py[5];
    px[0] = b->rx;
    py[0] = b->ry;
    if (!b->rotated) {
        double xs[4] = {b->hl, -b->hl, -b->hl, b->hl}, ys[4] = {b->hw, b->hw, -b->hw, -b->hw};
        for (int k = 0; k < 4; k++) {
            px[k + 1] = b->rx + xs[k];
            py[k + 1] = b->ry + ys[k];
        }
    } else {
        double lc = b->hl * b->c, ls = b->hl * b->s, wc = b->hw * b->c, ws = b->hw * b->s;
        px[1] = b->rx + lc - ws; py[1] = b->ry + ls + wc;
        px[2] = b->rx - lc - ws; py[2] = b->ry - ls + wc;
        px[3] = b->rx - lc + ws; py[3] = b->ry - ls - wc;
        px[4] = b->rx + lc + ws; py[4] = b->ry + ls - wc;
    }
    int unsure = 0;
    for (int k = 0; k < 5; k++) {
        int state = CLEAR;
        for (Py_ssize_t i = 0; i < m; i++) {
            int r = blocks(&boxes[occ[i]], px[k], py[k], slack);
            if (r == BLOCKED) {
                state = BLOCKED;
                if (i > 0) {  /* test this blocker first for the next sight line */
                    Py_ssize_t first = occ[i];
                    occ[i] = occ[0];
                    occ[0] = first;
                }
                break;
            }
            if (r == TOO_CLOSE) state = TOO_CLOSE;
        }
        if (state == CLEAR) return 1;
        if (state == TOO_CLOSE) unsure = 1;
    }
    return unsure ? -1 : 0;
}

/* A box (cx, cy, heading, half_length, half_width) as the sight-line test sees it from the eye. */
static void make_box(double cx, double cy, double h, double hl, double hw, double ex, double ey, double shrink,
                     double grow, Box *out) {
    out->rx = cx - ex;
    out->ry = cy - ey;
    out->hl = hl;
    out->hw = hw;
    out->a = hl - shrink;
    out->w = hw - shrink;
    out->rotated = h != 0.0;
    if (out->rotated) {
        out->c = cos(h);
        out->s = sin(h);
        out->eox = -(out->rx * out->c + out->ry * out->s);
        out->eoy = out->rx * out->s - out->ry * out->c;
    }
    double d = hypot(out->rx, out->ry), r = hypot(hl, hw) * (1.0 + grow) + grow;
    out->near = d - r;
    out->far = d + r;
}

static int read_box(PyObject *row, double ex, double ey, double shrink, double grow, Box *out) {
    PyObject *seq = PySequence_Fast(row, "each box must be a sequence (cx, cy, heading, half_length, half_width, ...)");
    if (seq == NULL) return -1;
    if (PySequence_Fast_GET_SIZE(seq) < 5) {
        Py_DECREF(seq);
        PyErr_SetString(PyExc_ValueError,
                        "each box needs at least 5 values (cx, cy, heading, half_length, half_width)");
        return -1;
    }
    PyObject **items = PySequence_Fast_ITEMS(seq);
    double v[5];
    for (int k = 0; k < 5; k++) {
        v[k] = PyFloat_AsDouble(items[k]);
        if (v[k] == -1.0 && PyErr_Occurred()) {
            Py_DECREF(seq);
            return -1;
        }
    }
    Py_DECREF(seq);
    make_box(v[0], v[1], v[2], v[3], v[4], ex, ey, shrink, grow, out);
    return 0;
}

static PyObject *visible_targets(PyObject *Py_UNUSED(module), PyObject *args) {
    double ex, ey, slack, shrink, grow;
    PyObject *rows;
    Py_ssize_t n_targets, start, enough;
    if (!PyArg_ParseTuple(args, "ddOnnnddd:visible_targets", &ex, &ey, &rows, &n_targets, &start, &enough,
                          &slack, &shrink, &grow))
        return NULL;
    PyObject *seq = PySequence_Fast(rows, "boxes must be a sequence of rows");
    if (seq == NULL) return NULL;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    if (n_targets < 0 || n_targets > n || start < 0) {
        Py_DECREF(seq);
        PyErr_SetString(PyExc_ValueError, "need 0 <= start and 0 <= n_targets <= len(boxes)");
        return NULL;
    }
    Box stack_boxes[64];
    Py_ssize_t stack_occ[64];
    Box *boxes = stack_boxes;
    Py_ssize_t *occ = stack_occ;
    if (n > 64) {
        boxes = PyMem_Malloc(n * sizeof(Box));
        occ = PyMem_Malloc(n * sizeof(Py_ssize_t));
        if (boxes == NULL || occ == NULL) {
            PyMem_Free(boxes);
            PyMem_Free(occ);
            Py_DECREF(seq);
            return PyErr_NoMemory();
        }
    }
    PyObject *out = NULL;
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (Py_ssize_t j = 0; j < n; j++)
        if (read_box(items[j], ex, ey, shrink, grow, &boxes[j]) < 0) goto done;
    out = PyList_New(0);
    if (out == NULL) goto done;
    Py_ssize_t found = 0;
    for (Py_ssize_t t = start; t < n_targets; t++) {
        int seen = sees(boxes, n, t, occ, slack);
        if (seen < 0) {  /* too close to call: visible_mask decides */
            Py_CLEAR(out);
            out = Py_NewRef(Py_None);
            goto done;
        }
        if (PyList_Append(out, seen ? Py_True : Py_False) < 0) {
            Py_CLEAR(out);
            goto done;
        }
        if (seen && ++found == enough) break;
    }
done:
    if (boxes != stack_boxes) {
        PyMem_Free(boxes);
        PyMem_Free(occ);
    }
    Py_DECREF(seq);
    return out;
}

/* sumo.SumoSession.agent_rows_py: one row (cx, cy, heading, half_length, half_width, vx, vy, kind) per
 * vehicle of the context subscription, skipping the ego and its helpers. */
static PyObject *agent_rows(PyObject *Py_UNUSED(module), PyObject *args) {
    PyObject *results, *ego, *special, *sizes, *default_size, *pos_key, *ang_key, *spd_key, *obstacle;
    PyObject *kind_static, *kind_vehicle;
    if (!PyArg_ParseTuple(args, "O!OO!O!OOOOOOO:agent_rows", &PyDict_Type, &results, &ego, &PySet_Type, &special,
                          &PyDict_Type, &sizes, &default_size, &pos_key, &ang_key, &spd_key, &obstacle, &kind_static,
                          &kind_vehicle))
        return NULL;
    PyObject *ids = PyList_New(0), *rows = PyList_New(0);
    if (ids == NULL || rows == NULL) goto fail;
    const double deg_to_rad = Py_MATH_PI / 180.0;  /* math.radians(x) is x * (pi / 180) */
    Py_ssize_t pos = 0;
    PyObject *vid, *values;
    while (PyDict_Next(results, &pos, &vid, &values)) {
        int skip = PyObject_RichCompareBool(vid, ego, Py_EQ);
        if (skip == 0) skip = PySet_Contains(special, vid);
        if (skip < 0) goto fail;
        if (skip) continue;
        PyObject *size = PyDict_GetItemWithError(sizes, vid);
        if (size == NULL && PyErr_Occurred()) goto fail;
        double length, width;
        if (!PyArg_ParseTuple(size ? size : default_size, "dd", &length, &width)) goto fail;
        PyObject *xy = PyDict_GetItemWithError(values, pos_key);
        PyObject *ang = xy ? PyDict_GetItemWithError(values, ang_key) : NULL;
        PyObject *spd = ang ? PyDict_GetItemWithError(values, spd_key) : NULL;
        if (spd == NULL) {
            if (!PyErr_Occurred())
                PyErr_SetString(PyExc_KeyError, "subscription result lacks position, angle or speed");
            goto fail;
        }
        double fx, fy;
        if (!PyArg_ParseTuple(xy, "dd", &fx, &fy)) goto fail;
        double angle = PyFloat_AsDouble(ang), speed = PyFloat_AsDouble(spd);
        if (PyErr_Occurred()) goto fail;
        double heading = (90.0 - angle) * deg_to_rad;
        double c = cos(heading), s = sin(heading);
        int is_obstacle = PyObject_RichCompareBool(vid, obstacle, Py_EQ);
        if (is_obstacle < 0) goto fail;
        PyObject *row = Py_BuildValue("(dddddddO)", fx - 0.5 * length * c, fy - 0.5 * length * s, heading,
                                      0.5 * length, 0.5 * width, speed * c, speed * s,
                                      is_obstacle ? kind_static : kind_vehicle);
        if (row == NULL) goto fail;
        int bad = PyList_Append(rows, row) < 0;
        Py_DECREF(row);
        if (bad || PyList_Append(ids, vid) < 0) goto fail;
    }
    return Py_BuildValue("(NN)", ids, rows);
fail:
    Py_XDECREF(ids);
    Py_XDECREF(rows);
    return NULL;
}

/* The ego's frame for agent features (observation.agent_features' first lines). */
typedef struct {
    double x, y, c, s, lc, ls, evx, evy, lane_offset, lane_width, kind_ped, kind_static;
} EgoFrame;

static EgoFrame ego_frame(double x, double y, double heading, double speed, double lane_heading, double lane_offset,
                          double lane_width, double kind_ped, double kind_static) {
    EgoFrame e = {x, y, cos(heading), sin(heading), cos(lane_heading), sin(lane_heading), 0.0, 0.0, lane_offset,
                  lane_width, kind_ped, kind_static};
    e.evx = speed * e.c;
    e.evy = speed * e.s;
    return e;
}

/* The 9 features of one agent row, as observation.agent_features computes them; -1 with an exception
 * set when the lateral offset is not finite (round() refuses it). */
static int features(const EgoFrame *e, double cx, double cy, double hl, double vx, double vy, double kind,
                    double *f) {
    double rx = cx - e->x, ry = cy - e->y, rvx = vx - e->evx, rvy = vy - e->evy;
    double dx = rx * e->c + ry * e->s, dy = ry * e->c - rx * e->s, dvx = rvx * e->c + rvy * e->s;
    double lateral = (ry * e->lc - rx * e->ls + e->lane_offset) / e->lane_width;
    if (!isfinite(lateral)) {
        PyErr_SetString(isnan(lateral) ? PyExc_ValueError : PyExc_OverflowError,
                        "an agent's lateral offset is not finite");
        return -1;
    }
    double lanes = nearbyint(lateral) + 0.0;  /* round half to even, as round(); + 0.0: no -0.0 */
    if (lanes > 2.0) lanes = 2.0;
    else if (lanes < -2.0) lanes = -2.0;
    f[0] = 1.0;
    f[1] = dx;
    f[2] = dy;
    f[3] = dvx;
    f[4] = rvy * e->c - rvx * e->s;
    f[5] = lanes;
    f[6] = 2.0 * hl;
    f[7] = kind == e->kind_ped ? 1.0 : 0.0;
    f[8] = kind == e->kind_static ? 1.0 : 0.0;
    return 0;
}

/* Whether the ego closes on this agent (the risk term's lead): ahead in the ego lane, or a pedestrian
 * within 2.5 m of the ego's line. */
static int closes_on(const double *f) { return f[1] > 0 && (f[5] == 0.0 || (f[7] == 1.0 && fabs(f[2]) < 2.5)); }

/* agents.agents_view_py in one call: the part of env._observe that walks every agent row. Distances from
 * the eye come from Python's own math.hypot (handed in), so each is the float Python computes; the rows
 * within sensor range are sorted by (distance, row), as Python sorts (distance, row) tuples. */
typedef struct {
    double cx, cy, h, hl, hw, vx, vy, kind;
} Row;

static int read_row(PyObject *obj, Row *r) {
    PyObject *row = PySequence_Fast(obj, "each agent row must be a sequence");
    if (row == NULL) return -1;
    if (PySequence_Fast_GET_SIZE(row) != 8) {
        Py_DECREF(row);
        PyErr_SetString(PyExc_ValueError, "an agent row has 8 values (cx, cy, heading, hl, hw, vx, vy, kind)");
        return -1;
    }
    PyObject **v = PySequence_Fast_ITEMS(row);
    double *out = &r->cx;
    for (int k = 0; k < 8; k++) out[k] = PyFloat_AsDouble(v[k]);
    Py_DECREF(row);
    return PyErr_Occurred() ? -1 : 0;
}

/* geometry.box_overlap: the separating-axis test of the ego box (x, y, heading, hl, hw) and a row. */
static int overlaps(const double *a, const Row *b) {
    double ac = cos(a[2]), as = sin(a[2]), bc = cos(b->h), bs = sin(b->h);
    double dx = b->cx - a[0], dy = b->cy - a[1];
    double c_uu = fabs(ac * bc + as * bs), c_uv = fabs(as * bc - ac * bs);
    if (fabs(dx * ac + dy * as) >= a[3] + b->hl * c_uu + b->hw * c_uv) return 0;
    if (fabs(dy * ac - dx * as) >= a[4] + b->hl * c_uv + b->hw * c_uu) return 0;
    if (fabs(dx * bc + dy * bs) >= b->hl + a[3] * c_uu + a[4] * c_uv) return 0;
    return fabs(dy * bc - dx * bs) < b->hw + a[3] * c_uv + a[4] * c_uu;
}

static int by_distance(const void *a, const void *b) {
    const double *x = a, *y = b;  /* (distance, row) pairs */
    if (x[0] != y[0]) return x[0] < y[0] ? -1 : 1;
    return (x[1] > y[1]) - (x[1] < y[1]);
}

static int append_index(PyObject *list, Py_ssize_t i) {
    PyObject *k = PyLong_FromSsize_t(i);
    int bad = k == NULL || PyList_Append(list, k) < 0;
    Py_XDECREF(k);
    return bad ? -1 : 0;
}

static PyObject *agents_view(PyObject *Py_UNUSED(module), PyObject *args) {
    PyObject *rows, *hypot;
    double ex, ey, ego_box[5], ego_x, ego_y, ego_heading, ego_speed, lane_heading, lane_offset;
    double sensor_range, contact_radius, slack, shrink, grow, lane_width, kind_ped, kind_static;
    Py_ssize_t n_candidates, max_agents;
    if (!PyArg_ParseTuple(args, "Odd(ddddd)(dddddd)nnO(dddddddd):agents_view", &rows, &ex, &ey, &ego_box[0],
                          &ego_box[1], &ego_box[2], &ego_box[3], &ego_box[4], &ego_x, &ego_y, &ego_heading, &ego_speed,
                          &lane_heading, &lane_offset, &n_candidates, &max_agents, &hypot, &sensor_range,
                          &contact_radius, &slack, &shrink, &grow, &lane_width, &kind_ped, &kind_static))
        return NULL;
    if (max_agents < 1) {
        PyErr_SetString(PyExc_ValueError, "max_agents must be at least 1");
        return NULL;
    }
    PyObject *seq = PySequence_Fast(rows, "rows must be a sequence of agent rows");
    if (seq == NULL) return NULL;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq), m = 0, nn = n ? n : 1;
    PyObject **items = PySequence_Fast_ITEMS(seq);
    Row *parsed = PyMem_Malloc(nn * sizeof(Row));
    double *pairs = PyMem_Malloc(nn * 2 * sizeof(double));
    Box *boxes = PyMem_Malloc(nn * sizeof(Box));
    Py_ssize_t *occ = PyMem_Malloc(nn * sizeof(Py_ssize_t)), *order = PyMem_Malloc(nn * sizeof(Py_ssize_t));
    PyObject *hits = PyList_New(0), *candidates = PyList_New(0), *occluders = PyList_New(0);
    PyObject *visible = PyList_New(0), *feats = PyList_New(0), *lead = NULL, *result = NULL;
    if (!parsed || !pairs || !boxes || !occ || !order) {
        PyErr_NoMemory();
        goto done;
    }
    if (!hits || !candidates || !occluders || !visible || !feats) goto done;
    for (Py_ssize_t i = 0; i < n; i++) {  /* distances, in range, contacts (row order) */
        Row *r = &parsed[i];
        if (read_row(items[i], r) < 0) goto done;
        PyObject *dxy[2] = {PyFloat_FromDouble(r->cx - ex), PyFloat_FromDouble(r->cy - ey)};
        PyObject *dist = (dxy[0] && dxy[1]) ? PyObject_Vectorcall(hypot, dxy, 2, NULL) : NULL;
        Py_XDECREF(dxy[0]);
        Py_XDECREF(dxy[1]);
        if (dist == NULL) goto done;
        double d = PyFloat_AsDouble(dist);
        Py_DECREF(dist);
        if (d == -1.0 && PyErr_Occurred()) goto done;
        if (d <= sensor_range) {
            pairs[2 * m] = d;
            pairs[2 * m + 1] = (double)i;
            m++;
            if (d < contact_radius && overlaps(ego_box, r) && append_index(hits, i) < 0) goto done;
        }
    }
    qsort(pairs, m, 2 * sizeof(double), by_distance);
    Py_ssize_t nc = m < n_candidates ? m : n_candidates, no = 0;
    double reach = nc ? pairs[2 * (nc - 1)] : 0.0;
    for (Py_ssize_t k = 0; k < m; k++) {  /* candidates, then the farther rows that can hide them */
        Py_ssize_t i = (Py_ssize_t)pairs[2 * k + 1];
        if (k >= nc && !(pairs[2 * k] - parsed[i].hl <= reach)) continue;
        if ((k < nc && append_index(candidates, i) < 0) || append_index(occluders, i) < 0) goto done;
        const Row *r = &parsed[i];
        make_box(r->cx, r->cy, r->h, r->hl, r->hw, ex, ey, shrink, grow, &boxes[no]);
        order[no++] = i;
    }
    EgoFrame frame = ego_frame(ego_x, ego_y, ego_heading, ego_speed, lane_heading, lane_offset, lane_width, kind_ped,
                               kind_static);
    Py_ssize_t n_seen = 0, found = 0;
    for (Py_ssize_t t = 0; t < nc && found < max_agents; t++) {  /* sight lines, up to K visible */
        int seen = sees(boxes, no, t, occ, slack);
        if (seen < 0) {  /* too close to call: the caller asks visible_mask */
            result = Py_NewRef(Py_None);
            goto done;
        }
        n_seen = t + 1;
        if (!seen) continue;
        found++;  /* one of the K nearest visible: its features */
        if (append_index(visible, order[t]) < 0) goto done;
        const Row *r = &parsed[order[t]];
        double f[9];
        if (features(&frame, r->cx, r->cy, r->hl, r->vx, r->vy, r->kind, f) < 0) goto done;
        for (int j = 0; j < 9; j++) {
            PyObject *v = PyFloat_FromDouble(f[j]);
            int bad = v == NULL || PyList_Append(feats, v) < 0;
            Py_XDECREF(v);
            if (bad) goto done;
        }
        if (lead == NULL && closes_on(f) && (lead = Py_BuildValue("(ddd)", f[1], f[3], f[6])) == NULL) goto done;
    }
    result = Py_BuildValue("(OOOnOOO)", hits, candidates, occluders, n_seen, visible, feats, lead ? lead : Py_None);
done:
    PyMem_Free(parsed);
    PyMem_Free(pairs);
    PyMem_Free(boxes);
    PyMem_Free(occ);
    PyMem_Free(order);
    Py_XDECREF(hits);
    Py_XDECREF(candidates);
    Py_XDECREF(occluders);
    Py_XDECREF(visible);
    Py_XDECREF(feats);
    Py_XDECREF(lead);
    Py_DECREF(seq);
    return result;
}

/* observation.vector_py: out[k] = float32(part[k] / divisor[k]) * scale[k] for the head, float32(agent
 * value) * scale[k] for the agent slots (zeros past the last agent), clipped to [-clip, clip]. */
static PyObject *fill_vector(PyObject *Py_UNUSED(module), PyObject *args) {
    PyObject *out_obj, *scales_obj, *head, *divisors, *agents;
    double clip;
    if (!PyArg_ParseTuple(args, "OOOOOd:fill_vector", &out_obj, &scales_obj, &head, &divisors, &agents, &clip))
        return NULL;
    Py_buffer out, scales;
    if (PyObject_GetBuffer(out_obj, &out, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) return NULL;
    if (PyObject_GetBuffer(scales_obj, &scales, PyBUF_C_CONTIGUOUS) < 0) {
        PyBuffer_Release(&out);
        return NULL;
    }
    PyObject *hseq = NULL, *dseq = NULL, *aseq = NULL, *result = NULL;
    Py_ssize_t size = out.len / (Py_ssize_t)sizeof(float);
    if (out.itemsize != sizeof(float) || scales.itemsize != sizeof(float) || scales.len != out.len) {
        PyErr_SetString(PyExc_ValueError, "out and scales must be float32 arrays of one length");
        goto done;
    }
    hseq = PySequence_Fast(head, "head must be a sequence");
    dseq = hseq ? PySequence_Fast(divisors, "divisors must be a sequence") : NULL;
    aseq = dseq ? PySequence_Fast(agents, "agents must be a sequence") : NULL;
    if (aseq == NULL) goto done;
    Py_ssize_t nh = PySequence_Fast_GET_SIZE(hseq), na = PySequence_Fast_GET_SIZE(aseq);
    if (PySequence_Fast_GET_SIZE(dseq) != nh || nh > size) {
        PyErr_SetString(PyExc_ValueError, "head and divisors must have one length, at most the vector's");
        goto done;
    }
    float *o = out.buf;
    const float *sc = scales.buf, lo = (float)-clip, hi = (float)clip;
    for (Py_ssize_t k = 0; k < size; k++) {
        double v = 0.0;
        if (k < nh) {
            double part = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(hseq, k));
            double divisor = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(dseq, k));
            v = part / divisor;
        } else if (k - nh < na) {
            v = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(aseq, k - nh));
        }
        if (PyErr_Occurred()) goto done;
        float f = (float)v * sc[k];
        o[k] = f < lo ? lo : (f > hi ? hi : f);  /* NaN stays NaN, as numpy's clip */
    }
    result = Py_NewRef(out_obj);
done:
    Py_XDECREF(hseq);
    Py_XDECREF(dseq);
    Py_XDECREF(aseq);
    PyBuffer_Release(&out);
    PyBuffer_Release(&scales);
    return result;
}

/* RoadGeometry.locate's search: the nearest external segment to (x, y) and whether any segment's
 * surface holds the point. segments: float64 buffer of rows (x0, y0, dx, dy, len2, hw2, external). */
static PyObject *nearest_segment(PyObject *Py_UNUSED(module), PyObject *args) {
    PyObject *seg_obj;
    double x, y;
    if (!PyArg_ParseTuple(args, "Odd:nearest_segment", &seg_obj, &x, &y)) return NULL;
    Py_buffer view;
    if (PyObject_GetBuffer(seg_obj, &view, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    if (view.itemsize != sizeof(double) || view.len % (7 * sizeof(double)) != 0) {
        PyBuffer_Release(&view);
        PyErr_SetString(PyExc_ValueError, "segments must be a float64 buffer of 7-value rows");
        return NULL;
    }
    const double *seg = view.buf;
    Py_ssize_t n = view.len / (Py_ssize_t)(7 * sizeof(double)), best_k = -1;
    double best_d2 = INFINITY, best_t = 0.0;
    int on_road = 0;
    for (Py_ssize_t k = 0; k < n; k++, seg += 7) {
        double rx = x - seg[0], ry = y - seg[1];
        double t = (rx * seg[2] + ry * seg[3]) / seg[4];
        t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
        double cx = rx - t * seg[2], cy = ry - t * seg[3];
        double d2 = cx * cx + cy * cy;
        if (d2 <= seg[5]) on_road = 1;
        if (seg[6] != 0.0 && d2 < best_d2) {
            best_k = k;
            best_d2 = d2;
            best_t = t;
        }
    }
    PyBuffer_Release(&view);
    return Py_BuildValue("(nddO)", best_k, best_d2, best_t, on_road ? Py_True : Py_False);
}

static PyMethodDef methods[] = {
    {"visible_targets", visible_targets, METH_VARARGS,
     "visible_targets(eye_x, eye_y, boxes, n_targets, start, enough, slack, shrink, grow) -> list[bool] | None\n\n"
     "Which of boxes[start:n_targets] the eye sees past every other box (None: a margin within slack)."},
    {"agent_rows", agent_rows, METH_VARARGS,
     "agent_rows(results, ego, special, sizes, default_size, pos_key, ang_key, spd_key, obstacle, kind_static,\n"
     "           kind_vehicle) -> (ids, rows)\n\nSumoSession.agent_rows_py over a context subscription's results."},
    {"agents_view", agents_view, METH_VARARGS,
     "agents_view(rows, eye_x, eye_y, ego_box, ego, n_candidates, max_agents, hypot, constants)\n"
     "    -> (hits, candidates, occluders, n_seen, visible_rows, features, lead) | None\n\n"
     "env.agents_view_py in one call (None: a sight line too close to call; see _native.c)."},
    {"fill_vector", fill_vector, METH_VARARGS,
     "fill_vector(out, scales, head, divisors, agents, clip) -> out\n\nobservation.vector_py into a float32 array."},
    {"nearest_segment", nearest_segment, METH_VARARGS,
     "nearest_segment(segments, x, y) -> (k, d2, t, on_road)\n\nThe search of RoadGeometry.locate."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "_native",
    .m_doc = "The env's per-step kernels in C (see hcrmp_data/sim/native.py).",
    .m_size = -1,
    .m_methods = methods,
};

PyMODINIT_FUNC PyInit__native(void) { return PyModule_Create(&module); }
