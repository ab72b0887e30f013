/* The search of app/engine/mapf/sipp.py, compiled: the same states, keys, tie-breaks and
 * pruning, so it returns the same path as the Python function for the same input (the tests
 * compare the two). See sipp.py for the algorithm (Phillips & Likhachev, ICRA 2011) and for
 * the bound on the goal's last safe interval.
 *
 * search(neighbors, starts, ends, agents, keys, start, t0, goal, h, ready, k0, deadline, clock,
 *        cancel) -> (cells or None, expanded, stopped)
 *   neighbors: list of tuples of free cells; starts/ends/agents: the reservation table's dicts
 *   (cell -> sorted list of ints); keys: list(range(size)), the dicts' keys as objects;
 *   h: a C-contiguous int32 buffer of distances to the goal (negative: unreachable);
 *   deadline: a float or None, read with clock() every 2048 expansions, like cancel();
 *   stopped: 0, 1 (the deadline) or 2 (cancel). The caller checks the goal and the start.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define FOREVER ((int64_t)1 << 40)

typedef struct {
    int64_t f, h, negt, counter;
    int64_t v, k, node, cu, cg, clatest, cnext, cagent;
} Entry;

typedef struct {
    Entry *a;
    Py_ssize_t n, cap;
} Heap;

static int entry_less(const Entry *x, const Entry *y) {
    if (x->f != y->f) return x->f < y->f;
    if (x->h != y->h) return x->h < y->h;
    if (x->negt != y->negt) return x->negt < y->negt;
    return x->counter < y->counter;
}

static int heap_push(Heap *hp, const Entry *e) {
    if (hp->n == hp->cap) {
        Py_ssize_t cap = hp->cap ? hp->cap * 2 : 256;
        Entry *a = realloc(hp->a, (size_t)cap * sizeof(Entry));
        if (!a) return -1;
        hp->a = a;
        hp->cap = cap;
    }
    Py_ssize_t i = hp->n++;
    while (i > 0) {
        Py_ssize_t p = (i - 1) / 2;
        if (!entry_less(e, &hp->a[p])) break;
        hp->a[i] = hp->a[p];
        i = p;
    }
    hp->a[i] = *e;
    return 0;
}

static void heap_pop(Heap *hp, Entry *out) {
    *out = hp->a[0];
    Entry last = hp->a[--hp->n];
    Py_ssize_t i = 0, n = hp->n;
    for (;;) {
        Py_ssize_t c = 2 * i + 1;
        if (c >= n) break;
        if (c + 1 < n && entry_less(&hp->a[c + 1], &hp->a[c])) c++;
        if (!entry_less(&hp->a[c], &last)) break;
        hp->a[i] = hp->a[c];
        i = c;
    }
    if (n > 0) hp->a[i] = last;
}

/* best arrival per state (cell + size * interval): open addressing, linear probing */
typedef struct {
    int64_t *keys, *vals;
    size_t cap, n;
} Map;

static int map_init(Map *m, size_t cap) {
    m->keys = malloc(cap * sizeof(int64_t));
    m->vals = malloc(cap * sizeof(int64_t));
    if (!m->keys || !m->vals) return -1;
    memset(m->keys, 0xff, cap * sizeof(int64_t)); /* -1: empty */
    m->cap = cap;
    m->n = 0;
    return 0;
}

static size_t map_slot(const Map *m, int64_t key) {
    uint64_t x = (uint64_t)key * 0x9E3779B97F4A7C15ull;
    size_t i = (size_t)(x >> 17) & (m->cap - 1);
    while (m->keys[i] != -1 && m->keys[i] != key) i = (i + 1) & (m->cap - 1);
    return i;
}

static int64_t map_get(const Map *m, int64_t key) {
    size_t i = map_slot(m, key);
    return m->keys[i] == key ? m->vals[i] : FOREVER;
}

static int map_set(Map *m, int64_t key, int64_t val) {
    if (2 * (m->n + 1) > m->cap) {
        Map bigger;
        if (map_init(&bigger, m->cap * 2) < 0) return -1;
        for (size_t i = 0; i < m->cap; i++)
            if (m->keys[i] != -1) {
                size_t j = map_slot(&bigger, m->keys[i]);
                bigger.keys[j] = m->keys[i];
                bigger.vals[j] = m->vals[i];
                bigger.n++;
            }
        free(m->keys);
        free(m->vals);
        *m = bigger;
    }
    size_t i = map_slot(m, key);
    if (m->keys[i] == -1) m->n++;
    m->keys[i] = key;
    m->vals[i] = val;
    return 0;
}

typedef struct {
    int64_t *cell, *time, *parent;
    Py_ssize_t n, cap;
} Nodes;

static int64_t nodes_add(Nodes *nd, int64_t cell, int64_t time, int64_t parent) {
    if (nd->n == nd->cap) {
        Py_ssize_t cap = nd->cap ? nd->cap * 2 : 256;
        int64_t *c = realloc(nd->cell, (size_t)cap * sizeof(int64_t));
        if (!c) return -1;
        nd->cell = c;
        int64_t *t = realloc(nd->time, (size_t)cap * sizeof(int64_t));
        if (!t) return -1;
        nd->time = t;
        int64_t *p = realloc(nd->parent, (size_t)cap * sizeof(int64_t));
        if (!p) return -1;
        nd->parent = p;
        nd->cap = cap;
    }
    nd->cell[nd->n] = cell;
    nd->time[nd->n] = time;
    nd->parent[nd->n] = parent;
    return nd->n++;
}

typedef struct {
    PyObject *starts, *ends, *agents, *keys;
    Py_ssize_t size;
    Heap heap;
    Map best;
    Nodes nodes;
    int64_t counter, ready;
} Search;

/* the reservation lists of a cell (borrowed; NULL: none) */
static PyObject *cell_list(PyObject *dict, Search *s, int64_t v) {
    return PyDict_GetItem(dict, PyList_GET_ITEM(s->keys, v));
}

static inline int64_t item(PyObject *list, Py_ssize_t k) {
    return PyLong_AsLongLong(PyList_GET_ITEM(list, k));
}

static Py_ssize_t bisect_left(PyObject *list, int64_t x) {
    if (!list) return 0;
    Py_ssize_t lo = 0, hi = PyList_GET_SIZE(list);
    while (lo < hi) {
        Py_ssize_t mid = (lo + hi) / 2;
        if (item(list, mid) < x) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

static inline int64_t key_of(int64_t t, int64_t hv, int64_t ready) {
    int64_t f = t + hv;
    return f > ready ? f : ready;
}

/* sipp.py's move(): arrive on v in its safe interval k or a later one */
static int move(Search *s, int64_t u_node, int64_t g, int64_t latest, int64_t next_u, int64_t next_u_agent,
                int64_t v, int64_t k, int64_t hv) {
    PyObject *vs = cell_list(s->starts, s, v), *ve = cell_list(s->ends, s, v);
    Py_ssize_t n = vs ? PyList_GET_SIZE(vs) : 0;
    int64_t g1 = g + 1;
    while (k <= n) {
        int64_t lo = k > 0 ? item(ve, k - 1) + 1 : 0;
        if (lo > latest) return 0;
        int64_t hi = k < n ? item(vs, k) - 1 : FOREVER;
        int64_t t = g1 > lo ? g1 : lo;
        int swap = 0;
        if (t == next_u && k > 0 && lo == t) {
            PyObject *va = cell_list(s->agents, s, v);
            swap = item(va, k - 1) == next_u_agent;
        }
        if (t <= hi && t <= latest && !swap) {
            int64_t key = v + (int64_t)s->size * k;
            if (t < map_get(&s->best, key)) {
                if (map_set(&s->best, key, t) < 0) return -1;
                int64_t node = nodes_add(&s->nodes, v, t, u_node);
                if (node < 0) return -1;
                Entry e = {key_of(t, hv, s->ready), hv, -t, ++s->counter, v, k, node, -1, 0, 0, 0, 0};
                if (heap_push(&s->heap, &e) < 0) return -1;
            }
            if (k < n) {
                int64_t lo2 = item(ve, k) + 1;
                if (lo2 <= latest) {
                    int64_t t2 = g1 > lo2 ? g1 : lo2;
                    Entry e = {key_of(t2, hv, s->ready), hv, -t2, ++s->counter, v, k + 1, -1, u_node, g, latest,
                               next_u, next_u_agent};
                    if (heap_push(&s->heap, &e) < 0) return -1;
                }
            }
            return 0;
        }
        k++;
    }
    return 0;
}

static PyObject *path_of(Search *s, int64_t end, int64_t t0) {
    Py_ssize_t hops = 0;
    for (int64_t nd = end; nd >= 0; nd = s->nodes.parent[nd]) hops++;
    int64_t *order = malloc((size_t)hops * sizeof(int64_t));
    if (!order) return PyErr_NoMemory();
    Py_ssize_t i = hops;
    for (int64_t nd = end; nd >= 0; nd = s->nodes.parent[nd]) order[--i] = nd;
    Py_ssize_t length = (Py_ssize_t)(s->nodes.time[end] - t0 + 1);
    PyObject *cells = PyList_New(length);
    if (!cells) {
        free(order);
        return NULL;
    }
    Py_ssize_t at = 0;
    int64_t here = s->nodes.cell[order[0]];
    for (Py_ssize_t j = 0; j < hops; j++) {
        int64_t cell = s->nodes.cell[order[j]], arrive = s->nodes.time[order[j]] - t0;
        while (at < arrive) PyList_SET_ITEM(cells, at++, PyLong_FromLongLong(here));
        PyList_SET_ITEM(cells, at++, PyLong_FromLongLong(cell));
        here = cell;
    }
    free(order);
    return cells;
}

static PyObject *search(PyObject *self, PyObject *args) {
    PyObject *neighbors, *starts, *ends, *agents, *keys, *h_obj, *deadline_obj, *clock, *cancel;
    long long start, t0, goal, ready, k0;
    if (!PyArg_ParseTuple(args, "O!O!O!O!O!LLLOLLOOO", &PyList_Type, &neighbors, &PyDict_Type, &starts, &PyDict_Type,
                          &ends, &PyDict_Type, &agents, &PyList_Type, &keys, &start, &t0, &goal, &h_obj, &ready, &k0,
                          &deadline_obj, &clock, &cancel))
        return NULL;
    Py_buffer hb;
    if (PyObject_GetBuffer(h_obj, &hb, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return NULL;
    if (hb.itemsize != 4 || !hb.format || (strcmp(hb.format, "i") != 0 && strcmp(hb.format, "<i") != 0
                                           && strcmp(hb.format, "=i") != 0)) {
        PyBuffer_Release(&hb);
        PyErr_SetString(PyExc_TypeError, "h: an int32 buffer");
        return NULL;
    }
    const int32_t *h = hb.buf;
    Py_ssize_t size = PyList_GET_SIZE(neighbors);
    if (hb.len / 4 < size || PyList_GET_SIZE(keys) < size || start < 0 || start >= size || goal < 0 || goal >= size) {
        PyBuffer_Release(&hb);
        PyErr_SetString(PyExc_ValueError, "search: the cells, keys and distances do not match");
        return NULL;
    }
    double deadline = 0.0;
    int has_deadline = deadline_obj != Py_None;
    if (has_deadline) {
        deadline = PyFloat_AsDouble(deadline_obj);
        if (deadline == -1.0 && PyErr_Occurred()) {
            PyBuffer_Release(&hb);
            return NULL;
        }
    }
    Search s = {starts, ends, agents, keys, size, {0}, {0}, {0}, 0, ready};
    PyObject *result = NULL, *cells = NULL;
    int stopped = 0;
    long long expanded = 0;
    if (map_init(&s.best, 1024) < 0) goto nomem;
    if (map_set(&s.best, start + (int64_t)size * k0, t0) < 0) goto nomem;
    if (nodes_add(&s.nodes, start, t0, -1) < 0) goto nomem;
    Entry first = {key_of(t0, h[start], ready), h[start], -t0, 0, start, k0, 0, -1, 0, 0, 0, 0};
    if (heap_push(&s.heap, &first) < 0) goto nomem;
    while (s.heap.n > 0) {
        Entry e;
        heap_pop(&s.heap, &e);
        if (e.cu >= 0) { /* a lazy continuation */
            if (move(&s, e.cu, e.cg, e.clatest, e.cnext, e.cagent, e.v, e.k, h[e.v]) < 0) goto nomem;
            if (PyErr_Occurred()) goto fail;
            continue;
        }
        int64_t u = e.v, ku = e.k, g = -e.negt;
        if (map_get(&s.best, u + (int64_t)size * ku) < g) continue;
        expanded++;
        if ((expanded & 2047) == 1) {
            if (has_deadline && clock != Py_None) {
                PyObject *now = PyObject_CallNoArgs(clock);
                if (!now) goto fail;
                double t = PyFloat_AsDouble(now);
                Py_DECREF(now);
                if (t == -1.0 && PyErr_Occurred()) goto fail;
                if (t >= deadline) {
                    stopped = 1;
                    break;
                }
            }
            if (cancel != Py_None) {
                PyObject *r = PyObject_CallNoArgs(cancel);
                if (!r) goto fail;
                int yes = PyObject_IsTrue(r);
                Py_DECREF(r);
                if (yes < 0) goto fail;
                if (yes) {
                    stopped = 2;
                    break;
                }
            }
        }
        PyObject *us = cell_list(starts, &s, u);
        Py_ssize_t nus = us ? PyList_GET_SIZE(us) : 0;
        int64_t next_u, next_u_agent, latest;
        if (ku < nus) {
            next_u = item(us, ku);
            next_u_agent = item(cell_list(agents, &s, u), ku);
            latest = next_u;
        } else {
            if (u == goal) {
                cells = path_of(&s, e.node, t0);
                if (!cells) goto fail;
                break;
            }
            next_u = FOREVER;
            next_u_agent = -1;
            latest = FOREVER;
        }
        PyObject *nb = PyList_GET_ITEM(neighbors, u);
        PyObject *fast = PySequence_Fast(nb, "neighbors: sequences of cells");
        if (!fast) goto fail;
        Py_ssize_t nn = PySequence_Fast_GET_SIZE(fast);
        PyObject **items = PySequence_Fast_ITEMS(fast);
        for (Py_ssize_t i = 0; i < nn; i++) {
            int64_t v = PyLong_AsLongLong(items[i]);
            if (v < 0 || v >= size) {
                Py_DECREF(fast);
                if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "neighbors: a cell out of the grid");
                goto fail;
            }
            int64_t hv = h[v];
            if (hv >= 0) {
                if (move(&s, e.node, g, latest, next_u, next_u_agent, v, bisect_left(cell_list(starts, &s, v), g + 2),
                         hv) < 0) {
                    Py_DECREF(fast);
                    goto nomem;
                }
            }
        }
        Py_DECREF(fast);
        if (PyErr_Occurred()) goto fail;
    }
    if (PyErr_Occurred()) goto fail;
    if (!cells) {
        cells = Py_None;
        Py_INCREF(cells);
    }
    result = Py_BuildValue("(NLi)", cells, expanded, stopped);
    goto done;
nomem:
    PyErr_NoMemory();
fail:
    Py_XDECREF(cells);
    result = NULL;
done:
    free(s.heap.a);
    free(s.best.keys);
    free(s.best.vals);
    free(s.nodes.cell);
    free(s.nodes.time);
    free(s.nodes.parent);
    PyBuffer_Release(&hb);
    return result;
}

static PyMethodDef methods[] = {
    {"search", search, METH_VARARGS, "SIPP's search (see app/engine/mapf/sipp.py)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_sipp", "SIPP's search, compiled (see sipp.py).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__sipp(void) { return PyModule_Create(&module); }
