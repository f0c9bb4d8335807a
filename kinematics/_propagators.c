/* The four gyro-only propagators of mavkin.kinematics.propagators, compiled.
 *
 * The same arithmetic as the Python reference (GyroPropagators), operation for
 * operation and in the same order, so that the two agree to the last bit where
 * the C library's sin, cos, atan2 and asin are Python's (they are the same libm):
 * built with -ffp-contract=off, since a fused multiply-add rounds once where
 * Python rounds twice. tests/test_propagators_compiled.py holds them to each other.
 *
 * Body rates in rad/s (FRD), time in s, quaternions scalar first, [NB] = R(q).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <structmember.h>

#include "_kernel.h"

typedef struct {
    PyObject_HEAD
    double q[4];          /* quaternion propagator (not sign-canonical) */
    double c[9];          /* DCM propagator, [BN] row-major */
    double s[3];          /* MRP propagator, |s| <= 1 */
    long switches;        /* MRP shadow-set switches */
    double roll, pitch, yaw; /* 3-2-1 Euler propagator */
    double limit, resume; /* rad: stop above, resume below */
    int singular;
    long singular_events, reinits;
    int have_prev;
    double prev[3];
    PyObject *quats;      /* the dict of the last quats() call, until the next step */
    PyObject *row;        /* the tuple of the last row() call, until the next step */
} Propagators;

/* Python's float % for a positive modulus: the result has the modulus' sign */
static double py_mod(double x, double m) {
    double r = fmod(x, m);
    if (r) {
        if ((m < 0) != (r < 0)) r += m;
    } else {
        r = copysign(0.0, m);
    }
    return r;
}


static void seed(Propagators *self, const double *q0) {
    double w = q0[0], x = q0[1], y = q0[2], z = q0[3];
    for (int i = 0; i < 4; i++) self->q[i] = q0[i];
    double *c = self->c;
    c[0] = w * w + x * x - y * y - z * z; c[1] = 2 * (x * y + w * z); c[2] = 2 * (x * z - w * y);
    c[3] = 2 * (x * y - w * z); c[4] = w * w - x * x + y * y - z * z; c[5] = 2 * (y * z + w * x);
    c[6] = 2 * (x * z + w * y); c[7] = 2 * (y * z - w * x); c[8] = w * w - x * x - y * y + z * z;
    double mw = w, mx = x, my = y, mz = z;
    if (!(q0[0] >= 0)) { mw = -w; mx = -x; my = -y; mz = -z; }
    self->s[0] = mx / (1 + mw); self->s[1] = my / (1 + mw); self->s[2] = mz / (1 + mw);
    self->switches = 0;
    kernel_to_attitude(w, x, y, z, &self->roll, &self->pitch, &self->yaw);
    self->singular = fabs(self->pitch) > self->limit;
    self->singular_events = 0;
    self->reinits = 0;
    self->have_prev = 0;
    Py_CLEAR(self->quats);
    Py_CLEAR(self->row);
}

static int read_quat(PyObject *obj, double *q) { return kernel_read_floats(obj, q, 4, "q"); }

static int Propagators_init(Propagators *self, PyObject *args, PyObject *kwds) {
    static char *kw[] = {"q", "singular_deg", "resume_deg", NULL};
    PyObject *qo;
    double sing = 85.0, res = 80.0;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O|dd", kw, &qo, &sing, &res)) return -1;
    double q[4];
    if (read_quat(qo, q) < 0) return -1;
    /* math.radians(d) is d * (pi / 180) */
    self->limit = sing * (M_PI / 180.0);
    self->resume = res * (M_PI / 180.0);
    seed(self, q);
    return 0;
}

static PyObject *Propagators_reset(Propagators *self, PyObject *qo) {
    double q[4];
    if (read_quat(qo, q) < 0) return NULL;
    seed(self, q);
    Py_RETURN_NONE;
}

static void dcm_step(double *c, double wx, double wy, double wz, double dt) {
    double ax = wx * dt, ay = wy * dt, az = wz * dt;
    double th2 = ax * ax + ay * ay + az * az, s, k;
    if (th2 < 1e-10) {
        s = 1.0 - th2 / 6.0; k = 0.5 - th2 / 24.0;
    } else {
        double th = sqrt(th2);
        s = sin(th) / th; k = (1.0 - cos(th)) / th2;
    }
    double r00 = 1.0 + k * (ax * ax - th2), r11 = 1.0 + k * (ay * ay - th2);
    double r22 = 1.0 + k * (az * az - th2);
    double r01 = s * az + k * ax * ay, r10 = -s * az + k * ax * ay;
    double r02 = -s * ay + k * ax * az, r20 = s * ay + k * ax * az;
    double r12 = s * ax + k * ay * az, r21 = -s * ax + k * ay * az;
    double n[9];
    n[0] = r00 * c[0] + r01 * c[3] + r02 * c[6]; n[1] = r00 * c[1] + r01 * c[4] + r02 * c[7];
    n[2] = r00 * c[2] + r01 * c[5] + r02 * c[8];
    n[3] = r10 * c[0] + r11 * c[3] + r12 * c[6]; n[4] = r10 * c[1] + r11 * c[4] + r12 * c[7];
    n[5] = r10 * c[2] + r11 * c[5] + r12 * c[8];
    n[6] = r20 * c[0] + r21 * c[3] + r22 * c[6]; n[7] = r20 * c[1] + r21 * c[4] + r22 * c[7];
    n[8] = r20 * c[2] + r21 * c[5] + r22 * c[8];
    /* Premerlani-Bizard renormalisation of rows 0 and 1, row 2 = r0 x r1 */
    double e = n[0] * n[3] + n[1] * n[4] + n[2] * n[5];
    double a0[3] = {n[0] - 0.5 * e * n[3], n[1] - 0.5 * e * n[4], n[2] - 0.5 * e * n[5]};
    double a1[3] = {n[3] - 0.5 * e * n[0], n[4] - 0.5 * e * n[1], n[5] - 0.5 * e * n[2]};
    double a2[3] = {a0[1] * a1[2] - a0[2] * a1[1], a0[2] * a1[0] - a0[0] * a1[2],
                    a0[0] * a1[1] - a0[1] * a1[0]};
    const double *rows[3] = {a0, a1, a2};
    for (int i = 0; i < 3; i++) {
        const double *r = rows[i];
        double f = 0.5 * (3.0 - (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]));
        c[3 * i] = r[0] * f; c[3 * i + 1] = r[1] * f; c[3 * i + 2] = r[2] * f;
    }
}

static void mrp_rate(double s0, double s1, double s2, double wx, double wy, double wz, double *k) {
    double n2 = s0 * s0 + s1 * s1 + s2 * s2;
    double sw = s0 * wx + s1 * wy + s2 * wz;
    double a = 1.0 - n2;
    k[0] = 0.25 * (a * wx + 2 * (s1 * wz - s2 * wy) + 2 * s0 * sw);
    k[1] = 0.25 * (a * wy + 2 * (s2 * wx - s0 * wz) + 2 * s1 * sw);
    k[2] = 0.25 * (a * wz + 2 * (s0 * wy - s1 * wx) + 2 * s2 * sw);
}

static void mrp_step(Propagators *self, double wx, double wy, double wz, double dt) {
    double s0 = self->s[0], s1 = self->s[1], s2 = self->s[2];
    double k1[3], k2[3], k3[3], k4[3], h = 0.5 * dt;
    mrp_rate(s0, s1, s2, wx, wy, wz, k1);
    mrp_rate(s0 + h * k1[0], s1 + h * k1[1], s2 + h * k1[2], wx, wy, wz, k2);
    mrp_rate(s0 + h * k2[0], s1 + h * k2[1], s2 + h * k2[2], wx, wy, wz, k3);
    mrp_rate(s0 + dt * k3[0], s1 + dt * k3[1], s2 + dt * k3[2], wx, wy, wz, k4);
    double c = dt / 6.0;
    s0 += c * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]);
    s1 += c * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]);
    s2 += c * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]);
    double n2 = s0 * s0 + s1 * s1 + s2 * s2;
    if (n2 > 1.0) {
        s0 = -s0 / n2; s1 = -s1 / n2; s2 = -s2 / n2;
        self->switches++;
    }
    self->s[0] = s0; self->s[1] = s1; self->s[2] = s2;
}

static void euler_rate(double roll, double pitch, double p, double q, double r, double *k) {
    double sr = sin(roll), cr = cos(roll), cp = cos(pitch);
    double yaw_dot = (sr * q + cr * r) / cp;
    k[0] = p + sin(pitch) * yaw_dot;
    k[1] = cr * q - sr * r;
    k[2] = yaw_dot;
}

static void euler_step(Propagators *self, double p, double q, double r, double dt) {
    if (self->singular) {
        double roll, pitch, yaw;
        kernel_to_attitude(self->q[0], self->q[1], self->q[2], self->q[3], &roll, &pitch, &yaw);
        if (fabs(pitch) < self->resume) {
            self->roll = roll; self->pitch = pitch; self->yaw = yaw;
            self->singular = 0;
            self->reinits++;
        }
        return;
    }
    double ro = self->roll, pi = self->pitch, ya = self->yaw;
    double k1[3], k2[3], k3[3], k4[3], h = 0.5 * dt;
    euler_rate(ro, pi, p, q, r, k1);
    euler_rate(ro + h * k1[0], pi + h * k1[1], p, q, r, k2);
    euler_rate(ro + h * k2[0], pi + h * k2[1], p, q, r, k3);
    euler_rate(ro + dt * k3[0], pi + dt * k3[1], p, q, r, k4);
    double c = dt / 6.0;
    ro += c * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]);
    pi += c * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]);
    ya += c * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]);
    if (fabs(pi) > self->limit) {
        self->singular = 1;
        self->singular_events++;
        return;
    }
    self->roll = py_mod(ro + M_PI, 2 * M_PI) - M_PI;
    self->pitch = pi;
    self->yaw = py_mod(ya + M_PI, 2 * M_PI) - M_PI;
}

static PyObject *Propagators_step(Propagators *self, PyObject *const *args, Py_ssize_t n) {
    if (n != 4) {
        PyErr_SetString(PyExc_TypeError, "step(gx, gy, gz, dt) takes 4 floats");
        return NULL;
    }
    double v[4];
    for (int i = 0; i < 4; i++) {
        v[i] = PyFloat_AsDouble(args[i]);
        if (v[i] == -1.0 && PyErr_Occurred()) return NULL;
    }
    double gx = v[0], gy = v[1], gz = v[2], dt = v[3];
    if (!self->have_prev || dt <= 0) {
        self->prev[0] = gx; self->prev[1] = gy; self->prev[2] = gz;
        self->have_prev = 1;
        if (dt <= 0) Py_RETURN_NONE;
    }
    double wx = 0.5 * (gx + self->prev[0]), wy = 0.5 * (gy + self->prev[1]);
    double wz = 0.5 * (gz + self->prev[2]);
    self->prev[0] = gx; self->prev[1] = gy; self->prev[2] = gz;
    Py_CLEAR(self->quats);
    Py_CLEAR(self->row);
    kernel_quat_step(self->q, wx, wy, wz, dt, self->q);
    dcm_step(self->c, wx, wy, wz, dt);
    mrp_step(self, wx, wy, wz, dt);
    euler_step(self, wx, wy, wz, dt);
    Py_RETURN_NONE;
}

static PyObject *list4(double a, double b, double c, double d) {
    double v[4] = {a, b, c, d};
    return kernel_floats(v, 4, 0);
}

static PyObject *dcm_quat(const double *c) {
    double tr = c[0] + c[4] + c[8];
    double t[4] = {1.0 + tr, 1.0 + 2 * c[0] - tr, 1.0 + 2 * c[4] - tr, 1.0 + 2 * c[8] - tr};
    int m = 0;
    for (int i = 1; i < 4; i++)
        if (t[i] > t[m]) m = i; /* the first of equal maxima, as Python's max */
    double r = 0.5 / sqrt(t[m]);
    double q[4];
    if (m == 0) {
        q[0] = t[0]; q[1] = c[5] - c[7]; q[2] = c[6] - c[2]; q[3] = c[1] - c[3];
    } else if (m == 1) {
        q[0] = c[5] - c[7]; q[1] = t[1]; q[2] = c[1] + c[3]; q[3] = c[6] + c[2];
    } else if (m == 2) {
        q[0] = c[6] - c[2]; q[1] = c[1] + c[3]; q[2] = t[2]; q[3] = c[5] + c[7];
    } else {
        q[0] = c[1] - c[3]; q[1] = c[6] + c[2]; q[2] = c[5] + c[7]; q[3] = t[3];
    }
    for (int i = 0; i < 4; i++) q[i] = q[i] * r;
    if (!(q[0] >= 0))
        for (int i = 0; i < 4; i++) q[i] = -q[i];
    return list4(q[0], q[1], q[2], q[3]);
}

static PyObject *euler_quat(double roll, double pitch, double yaw) {
    double cr = cos(roll / 2), sr = sin(roll / 2);
    double cp = cos(pitch / 2), sp = sin(pitch / 2);
    double cy = cos(yaw / 2), sy = sin(yaw / 2);
    double q[4] = {cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
                   cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr};
    if (!(q[0] >= 0))
        for (int i = 0; i < 4; i++) q[i] = -q[i];
    return list4(q[0], q[1], q[2], q[3]);
}

static int put(PyObject *d, const char *key, PyObject *v) {
    int rc = PyDict_SetItemString(d, key, v);
    Py_DECREF(v);
    return rc;
}

static PyObject *Propagators_quats(Propagators *self, PyObject *Py_UNUSED(ignored)) {
    if (self->quats) {
        Py_INCREF(self->quats);
        return self->quats;
    }
    PyObject *d = PyDict_New();
    if (!d) return NULL;
    const double *q = self->q;
    PyObject *qq = q[0] >= 0 ? list4(q[0], q[1], q[2], q[3]) : list4(-q[0], -q[1], -q[2], -q[3]);
    const double *s = self->s;
    double n2 = s[0] * s[0] + s[1] * s[1] + s[2] * s[2];
    double dd = 1.0 / (1.0 + n2);
    PyObject *mq = list4((1.0 - n2) * dd, 2 * s[0] * dd, 2 * s[1] * dd, 2 * s[2] * dd);
    PyObject *eq = self->singular ? Py_NewRef(Py_None) : euler_quat(self->roll, self->pitch, self->yaw);
    PyObject *dq = dcm_quat(self->c);
    if (!qq || !mq || !eq || !dq) { /* out of memory: nothing half-built is kept */
        Py_XDECREF(qq); Py_XDECREF(mq); Py_XDECREF(eq); Py_XDECREF(dq);
        Py_DECREF(d);
        return NULL;
    }
    /* put() takes each reference, whatever it returns: no short cut may skip one */
    int rc = put(d, "quat", qq);
    rc |= put(d, "dcm", dq);
    rc |= put(d, "mrp", mq);
    rc |= put(d, "euler321", eq);
    if (rc < 0) {
        Py_DECREF(d);
        return NULL;
    }
    self->quats = d;
    Py_INCREF(d);
    return d;
}

/* quats() as one tuple of 16 floats in its order (quat, dcm, mrp, euler321), NaN for a
 * None: the reference's GyroPropagators.row, read from the same dict */
static PyObject *Propagators_row(Propagators *self, PyObject *Py_UNUSED(ignored)) {
    static const char *names[4] = {"quat", "dcm", "mrp", "euler321"};
    if (self->row) {
        Py_INCREF(self->row);
        return self->row;
    }
    PyObject *d = Propagators_quats(self, NULL);
    if (!d) return NULL;
    double v[16];
    for (int i = 0; i < 4; i++) {
        PyObject *q = PyDict_GetItemString(d, names[i]);  /* borrowed */
        if (q == NULL || q == Py_None) {
            for (int j = 0; j < 4; j++) v[4 * i + j] = Py_NAN;
        } else if (kernel_read_floats(q, v + 4 * i, 4, "q") < 0) {
            Py_DECREF(d);
            return NULL;
        }
    }
    Py_DECREF(d);
    self->row = kernel_floats(v, 16, 1);
    Py_XINCREF(self->row);
    return self->row;
}

static PyObject *floats(const double *v, int n) { return kernel_floats(v, n, 0); }

static PyObject *get_q(Propagators *self, void *c) { return floats(self->q, 4); }
static PyObject *get_c(Propagators *self, void *c) { return floats(self->c, 9); }
static PyObject *get_s(Propagators *self, void *c) { return floats(self->s, 3); }
static PyObject *get_singular(Propagators *self, void *c) { return PyBool_FromLong(self->singular); }

static PyGetSetDef Propagators_getset[] = {
    {"q", (getter)get_q, NULL, "quaternion propagator (scalar first, not sign-canonical)", NULL},
    {"c", (getter)get_c, NULL, "DCM propagator [BN], 9 floats row-major", NULL},
    {"s", (getter)get_s, NULL, "MRP propagator", NULL},
    {"singular", (getter)get_singular, NULL, "3-2-1 Euler propagator stopped at its singularity", NULL},
    {NULL}
};

static PyMemberDef Propagators_members[] = {
    {"roll", T_DOUBLE, offsetof(Propagators, roll), READONLY, "Euler propagator roll (rad)"},
    {"pitch", T_DOUBLE, offsetof(Propagators, pitch), READONLY, "Euler propagator pitch (rad)"},
    {"yaw", T_DOUBLE, offsetof(Propagators, yaw), READONLY, "Euler propagator yaw (rad)"},
    {"switches", T_LONG, offsetof(Propagators, switches), READONLY, "MRP shadow-set switches"},
    {"singular_events", T_LONG, offsetof(Propagators, singular_events), READONLY, "Euler stops"},
    {"reinits", T_LONG, offsetof(Propagators, reinits), READONLY, "Euler restarts"},
    {NULL}
};

static PyMethodDef Propagators_methods[] = {
    {"step", (PyCFunction)(void (*)(void))Propagators_step, METH_FASTCALL,
     "step(gx, gy, gz, dt): one gyro sample (rad/s) after an interval dt (s)"},
    {"quats", (PyCFunction)Propagators_quats, METH_NOARGS,
     "each propagator's quaternion (the same dict until the next step)"},
    {"row", (PyCFunction)Propagators_row, METH_NOARGS,
     "quats() as one tuple of 16 floats, NaN for a None (the same until the next step)"},
    {"reset", (PyCFunction)Propagators_reset, METH_O, "reset(q): seed all four from q"},
    {NULL}
};

static int Propagators_traverse(Propagators *self, visitproc visit, void *arg) {
    Py_VISIT(self->quats);
    Py_VISIT(self->row);
    return 0;
}

static int Propagators_clear(Propagators *self) {
    Py_CLEAR(self->quats);
    Py_CLEAR(self->row);
    return 0;
}

static void Propagators_dealloc(Propagators *self) {
    PyObject_GC_UnTrack(self);
    Propagators_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyTypeObject PropagatorsType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "mavkin.kinematics._propagators.Propagators",
    .tp_doc = "The four gyro-only propagators seeded from one quaternion, compiled.",
    .tp_basicsize = sizeof(Propagators),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Propagators_init,
    .tp_dealloc = (destructor)Propagators_dealloc,
    .tp_traverse = (traverseproc)Propagators_traverse,
    .tp_clear = (inquiry)Propagators_clear,
    .tp_methods = Propagators_methods,
    .tp_members = Propagators_members,
    .tp_getset = Propagators_getset,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_propagators",
    "The gyro-only propagators in C (see mavkin.kinematics.propagators).", -1, NULL,
};

PyMODINIT_FUNC PyInit__propagators(void) {
    return kernel_module(&module, &PropagatorsType, "Propagators");
}
