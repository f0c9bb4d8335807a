/* What mavkin's C kernels (kinematics/_*.c) share: the exact
 * quaternion step, float vectors in and out of Python, a type added to a module.
 *
 * The arithmetic is the Python reference's, operation for operation (built with
 * -ffp-contract=off: a fused multiply-add rounds once where Python rounds twice).
 * Quaternions scalar first; rad/s, s.
 */
#ifndef MAVKIN_KERNEL_H
#define MAVKIN_KERNEL_H

#include <Python.h>
#include <math.h>

/* kinematics.scalar.quat_step: q (x) exp(w dt / 2) for a constant body rate w,
 * renormalised, into out (which may be q) */
static void kernel_quat_step(const double *q, double wx, double wy, double wz, double dt,
                             double *out) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double hx = 0.5 * wx * dt, hy = 0.5 * wy * dt, hz = 0.5 * wz * dt;
    double a2 = hx * hx + hy * hy + hz * hz, c, sc;
    if (a2 < 1e-8) {
        c = 1.0 - 0.5 * a2; sc = 1.0 - a2 / 6.0;
    } else {
        double a = sqrt(a2);
        c = cos(a); sc = sin(a) / a;
    }
    double px = hx * sc, py = hy * sc, pz = hz * sc;
    double nw = w * c - x * px - y * py - z * pz;
    double nx = w * px + x * c + y * pz - z * py;
    double ny = w * py - x * pz + y * c + z * px;
    double nz = w * pz + x * py - y * px + z * c;
    double inv = 1.0 / sqrt(nw * nw + nx * nx + ny * ny + nz * nz);
    out[0] = nw * inv; out[1] = nx * inv; out[2] = ny * inv; out[3] = nz * inv;
}

/* kinematics.scalar.quat_to_attitude: MAVLink 3-2-1 angles (rad) of a unit quaternion */
static inline double kernel_yaw(double w, double x, double y, double z) {
    return atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z));
}

static void kernel_to_attitude(double w, double x, double y, double z,
                               double *roll, double *pitch, double *yaw) {
    double sp = 2 * (w * y - z * x);
    *roll = atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y));
    *pitch = asin(fmax(-1.0, fmin(1.0, sp)));  /* Python's max(-1, min(1, sp)) */
    *yaw = kernel_yaw(w, x, y, z);
}

/* n floats from a Python sequence; -1 with a Python error naming ``what`` */
static int kernel_read_floats(PyObject *obj, double *v, Py_ssize_t n, const char *what) {
    if (PyTuple_CheckExact(obj) && PyTuple_GET_SIZE(obj) == n) {  /* the usual case */
        for (Py_ssize_t i = 0; i < n; i++) {
            v[i] = PyFloat_AsDouble(PyTuple_GET_ITEM(obj, i));
            if (v[i] == -1.0 && PyErr_Occurred()) return -1;
        }
        return 0;
    }
    PyObject *seq = PySequence_Fast(obj, "");
    if (!seq) {
        PyErr_Format(PyExc_TypeError, "%s must be a sequence of %zd floats", what, n);
        return -1;
    }
    if (PySequence_Fast_GET_SIZE(seq) != n) {
        Py_DECREF(seq);
        PyErr_Format(PyExc_ValueError, "%s must have %zd elements", what, n);
        return -1;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        v[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(seq, i));
        if (v[i] == -1.0 && PyErr_Occurred()) { Py_DECREF(seq); return -1; }
    }
    Py_DECREF(seq);
    return 0;
}

/* a new list (or tuple) of n floats */
static PyObject *kernel_floats(const double *v, Py_ssize_t n, int tuple) {
    PyObject *l = tuple ? PyTuple_New(n) : PyList_New(n);
    if (!l) return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *f = PyFloat_FromDouble(v[i]);
        if (!f) { Py_DECREF(l); return NULL; }
        if (tuple) PyTuple_SET_ITEM(l, i, f); else PyList_SET_ITEM(l, i, f);
    }
    return l;
}

/* ``type`` made ready and added to the module ``m`` as ``name``; -1 with an error */
static int kernel_add_type(PyObject *m, PyTypeObject *type, const char *name) {
    if (PyType_Ready(type) < 0) return -1;
    Py_INCREF(type);
    if (PyModule_AddObject(m, name, (PyObject *)type) < 0) {
        Py_DECREF(type);
        return -1;
    }
    return 0;
}

/* the module with ``type`` in it as ``name``, or NULL */
static PyObject *kernel_module(struct PyModuleDef *def, PyTypeObject *type, const char *name) {
    PyObject *m = PyModule_Create(def);
    if (!m) return NULL;
    if (kernel_add_type(m, type, name) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}

#endif
