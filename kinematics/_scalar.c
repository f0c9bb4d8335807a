/* Three of mavkin.kinematics.scalar's plain-float conversions in C, called per sample
 * several times over (the autopilot's and truth's attitudes, our own estimate):
 * quat_to_attitude, attitude_to_quat and nlerp. The Python functions are the reference:
 * the same operations in the same order, the same results to the bit and the same errors
 * (tests/test_scalar_compiled.py). Quaternions scalar first; MAVLink 3-2-1 angles, rad.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#include "_kernel.h"

static int read_n(PyObject *const *args, Py_ssize_t nargs, Py_ssize_t n, double *out,
                  const char *name) {
    if (nargs != n) {
        PyErr_Format(PyExc_TypeError, "%s() takes %zd arguments (%zd given)", name, n, nargs);
        return -1;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        out[i] = PyFloat_AsDouble(args[i]);
        if (out[i] == -1.0 && PyErr_Occurred()) return -1;
    }
    return 0;
}

static PyObject *quat_to_attitude(PyObject *m, PyObject *const *args, Py_ssize_t nargs) {
    double q[4], e[3];
    if (read_n(args, nargs, 4, q, "quat_to_attitude") < 0) return NULL;
    kernel_to_attitude(q[0], q[1], q[2], q[3], &e[0], &e[1], &e[2]);
    return kernel_floats(e, 3, 1);
}

/* math.cos and math.sin refuse an infinite angle (ValueError); C's return NaN */
static int finite_angle(double a) {
    if (isinf(a)) {
        PyErr_SetString(PyExc_ValueError, "math domain error");
        return 0;
    }
    return 1;
}

static PyObject *attitude_to_quat(PyObject *m, PyObject *const *args, Py_ssize_t nargs) {
    double e[3], q[4];
    if (read_n(args, nargs, 3, e, "attitude_to_quat") < 0) return NULL;
    double hr = e[0] / 2, hp = e[1] / 2, hy = e[2] / 2;
    if (!finite_angle(hr) || !finite_angle(hp) || !finite_angle(hy)) return NULL;
    double cr = cos(hr), sr = sin(hr), cp = cos(hp), sp = sin(hp), cy = cos(hy), sy = sin(hy);
    q[0] = cy * cp * cr + sy * sp * sr;
    q[1] = cy * cp * sr - sy * sp * cr;
    q[2] = cy * sp * cr + sy * cp * sr;
    q[3] = sy * cp * cr - cy * sp * sr;
    if (!(q[0] >= 0))  /* the reference's ``q if q[0] >= 0 else -q`` */
        for (int i = 0; i < 4; i++) q[i] = -q[i];
    return kernel_floats(q, 4, 0);
}

static PyObject *nlerp(PyObject *m, PyObject *const *args, Py_ssize_t nargs) {
    double q0[4], q1[4], a;
    if (nargs != 3) {
        PyErr_Format(PyExc_TypeError, "nlerp() takes 3 arguments (%zd given)", nargs);
        return NULL;
    }
    if (kernel_read_floats(args[0], q0, 4, "q0") < 0 || kernel_read_floats(args[1], q1, 4, "q1") < 0)
        return NULL;
    a = PyFloat_AsDouble(args[2]);
    if (a == -1.0 && PyErr_Occurred()) return NULL;
    double b = q0[0] * q1[0] + q0[1] * q1[1] + q0[2] * q1[2] + q0[3] * q1[3] >= 0 ? a : -a;
    double c = 1 - a, r[4];
    for (int i = 0; i < 4; i++) r[i] = c * q0[i] + b * q1[i];
    double n = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
    if (n == 0.0) {
        PyErr_SetString(PyExc_ZeroDivisionError, "float division by zero");
        return NULL;
    }
    for (int i = 0; i < 4; i++) r[i] = r[i] / n;
    return kernel_floats(r, 4, 0);
}

static PyMethodDef methods[] = {
    {"quat_to_attitude", (PyCFunction)(void (*)(void))quat_to_attitude, METH_FASTCALL,
     "quat_to_attitude(w, x, y, z): MAVLink (roll, pitch, yaw) of a unit quaternion (rad)"},
    {"attitude_to_quat", (PyCFunction)(void (*)(void))attitude_to_quat, METH_FASTCALL,
     "attitude_to_quat(roll, pitch, yaw): the canonical quaternion (w >= 0) of 3-2-1 angles"},
    {"nlerp", (PyCFunction)(void (*)(void))nlerp, METH_FASTCALL,
     "nlerp(q0, q1, a): normalised linear interpolation of unit quaternions, shortest way"},
    {NULL}
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_scalar",
    "Plain-float conversions in C (see mavkin.kinematics.scalar).", -1, methods,
};

PyMODINIT_FUNC PyInit__scalar(void) { return PyModule_Create(&module); }
