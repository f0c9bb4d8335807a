/* mavkin.vehicle._rows: the deferred statistics' gathering buffer.
 *
 * ``Rows().add(*parts)`` appends each part, a number or a sequence of numbers, as C
 * doubles, in order; ``take()`` hands the buffer over as a bytearray (for
 * numpy.frombuffer) and starts it again empty; ``tail(n)`` is the last n as floats.
 * ``analyze`` gathers some thirty floats per IMU sample into these buffers (its
 * statistics are computed a block at a time): array('d').extend took 60 ns a float,
 * converting them one by one through the iterator protocol, which was an eighth of the
 * estimation's time. The Python reference is mavkin.vehicle.rows.PyRows; the two give
 * the same bytes (tests/test_rows_compiled.py).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

typedef struct {
    PyObject_HEAD
    double *data;
    Py_ssize_t len; /* doubles held */
    Py_ssize_t cap;
} Rows;

static int reserve(Rows *r, Py_ssize_t extra) {
    if (extra <= r->cap - r->len) return 0;
    if (extra > PY_SSIZE_T_MAX / 2 / (Py_ssize_t)sizeof(double) - r->len) {
        PyErr_NoMemory();
        return -1;
    }
    Py_ssize_t cap = r->cap ? r->cap : 256;
    while (cap - r->len < extra) cap *= 2;
    double *d = PyMem_Realloc(r->data, (size_t)cap * sizeof(double));
    if (!d) {
        PyErr_NoMemory();
        return -1;
    }
    r->data = d;
    r->cap = cap;
    return 0;
}

/* one number as array('d') takes it: a float as it is, else its __float__ (int, bool,
 * numpy scalars); anything else is an error naming where it was */
static int number(PyObject *o, double *out, Py_ssize_t part, Py_ssize_t item) {
    if (PyFloat_Check(o)) {
        *out = PyFloat_AS_DOUBLE(o);
        return 0;
    }
    double v = PyFloat_AsDouble(o);
    if (v == -1.0 && PyErr_Occurred()) {
        if (!PyErr_ExceptionMatches(PyExc_TypeError)) return -1; /* an int too large */
        PyErr_Clear();
        if (item < 0)
            PyErr_Format(PyExc_TypeError, "Rows.add: part %zd is not a number or a sequence "
                         "of numbers (%.100s)", part, Py_TYPE(o)->tp_name);
        else
            PyErr_Format(PyExc_TypeError, "Rows.add: item %zd of part %zd is not a number "
                         "(%.100s)", item, part, Py_TYPE(o)->tp_name);
        return -1;
    }
    *out = v;
    return 0;
}

static int add_sequence(Rows *r, PyObject *seq, Py_ssize_t part) {
    PyObject *fast = PySequence_Fast(seq, "");
    if (!fast) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "Rows.add: part %zd is not a number or a sequence of "
                     "numbers (%.100s)", part, Py_TYPE(seq)->tp_name);
        return -1;
    }
    Py_ssize_t n = PySequence_Fast_GET_SIZE(fast);
    PyObject **items = PySequence_Fast_ITEMS(fast);
    int rc = reserve(r, n);
    for (Py_ssize_t i = 0; rc == 0 && i < n; i++) {
        rc = number(items[i], &r->data[r->len], part, i);
        if (rc == 0) r->len++;
    }
    Py_DECREF(fast);
    return rc;
}

/* all the parts or none: a bad one leaves the buffer as it was */
static PyObject *Rows_add(Rows *r, PyObject *const *args, Py_ssize_t nargs) {
    Py_ssize_t start = r->len;
    for (Py_ssize_t p = 0; p < nargs; p++) {
        PyObject *o = args[p];
        int rc;
        if (PyFloat_Check(o) || PyLong_Check(o)) {
            rc = reserve(r, 1);
            if (rc == 0) rc = number(o, &r->data[r->len], p, -1);
            if (rc == 0) r->len++;
        } else if (PyTuple_Check(o) || PyList_Check(o) || PySequence_Check(o)) {
            rc = add_sequence(r, o, p);
        } else {
            rc = reserve(r, 1);
            if (rc == 0) rc = number(o, &r->data[r->len], p, -1);
            if (rc == 0) r->len++;
        }
        if (rc < 0) {
            r->len = start;
            return NULL;
        }
    }
    Py_RETURN_NONE;
}

static PyObject *Rows_take(Rows *r, PyObject *unused) {
    PyObject *out = PyByteArray_FromStringAndSize((const char *)r->data,
                                                  r->len * (Py_ssize_t)sizeof(double));
    if (out) r->len = 0;
    return out;
}

static PyObject *Rows_tail(Rows *r, PyObject *arg) {
    Py_ssize_t n = PyLong_AsSsize_t(arg);
    if (n == -1 && PyErr_Occurred()) return NULL;
    if (n < 0 || n > r->len) {
        PyErr_Format(PyExc_ValueError, "Rows.tail: %zd of the %zd held", n, r->len);
        return NULL;
    }
    PyObject *out = PyTuple_New(n);
    if (!out) return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *f = PyFloat_FromDouble(r->data[r->len - n + i]);
        if (!f) {
            Py_DECREF(out);
            return NULL;
        }
        PyTuple_SET_ITEM(out, i, f);
    }
    return out;
}

static Py_ssize_t Rows_length(Rows *r) { return r->len; }

static PyObject *Rows_new(PyTypeObject *type, PyObject *args, PyObject *kwds) {
    if (PyTuple_GET_SIZE(args) || (kwds && PyDict_GET_SIZE(kwds))) {
        PyErr_SetString(PyExc_TypeError, "Rows() takes no arguments");
        return NULL;
    }
    Rows *r = (Rows *)type->tp_alloc(type, 0);
    if (r) {
        r->data = NULL;
        r->len = r->cap = 0;
    }
    return (PyObject *)r;
}

static void Rows_dealloc(Rows *r) {
    PyMem_Free(r->data);
    Py_TYPE(r)->tp_free((PyObject *)r);
}

static PyMethodDef Rows_methods[] = {
    {"add", (PyCFunction)(void (*)(void))Rows_add, METH_FASTCALL,
     "add(*parts): each part (a number, or a sequence of numbers) appended as doubles, "
     "in order; all of them or, on a bad one (TypeError), none"},
    {"take", (PyCFunction)Rows_take, METH_NOARGS,
     "take() -> bytearray: the doubles held (native order), the buffer empty after"},
    {"tail", (PyCFunction)Rows_tail, METH_O, "tail(n) -> tuple: the last n doubles"},
    {NULL, NULL, 0, NULL},
};

static PySequenceMethods Rows_as_sequence = {.sq_length = (lenfunc)Rows_length};

static PyTypeObject RowsType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "mavkin.vehicle._rows.Rows",
    .tp_basicsize = sizeof(Rows),
    .tp_dealloc = (destructor)Rows_dealloc,
    .tp_as_sequence = &Rows_as_sequence,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "A growing buffer of doubles: len() is how many it holds.",
    .tp_methods = Rows_methods,
    .tp_new = Rows_new,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_rows", "The deferred statistics' gathering buffer.", -1, NULL,
};

PyMODINIT_FUNC PyInit__rows(void) {
    if (PyType_Ready(&RowsType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (!m) return NULL;
    Py_INCREF(&RowsType);
    if (PyModule_AddObject(m, "Rows", (PyObject *)&RowsType) < 0) {
        Py_DECREF(&RowsType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
