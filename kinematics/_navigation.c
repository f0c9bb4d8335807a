/* The per-sample dead reckoning of mavkin.kinematics.navigation in C: the planar model
 * (Planar) and the GPS-aided strapdown (Strapdown), with the Python classes' attributes
 * and methods. The Python classes are the reference: the arithmetic here is theirs,
 * operation for operation (tests/test_navigation_compiled.py compares them to the bit).
 *
 * Local NED frame about a home point: m, m/s, m/s^2; rad, rad/s; s.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <math.h>

#include "_kernel.h"

static int read_args(PyObject *const *args, Py_ssize_t nargs, Py_ssize_t min, Py_ssize_t max,
                     double *out, const char *name) {
    if (nargs < min || nargs > max) {
        PyErr_Format(PyExc_TypeError, "%s takes %zd to %zd arguments (%zd given)", name, min,
                     max, nargs);
        return -1;
    }
    for (Py_ssize_t i = 0; i < nargs; i++) {
        out[i] = PyFloat_AsDouble(args[i]);
        if (out[i] == -1.0 && PyErr_Occurred()) return -1;
    }
    return 0;
}

/* what both keep: the time of the last step (s), and whether they were started */
typedef struct {
    double t;
    int has_t, started;
} Clock;

/* the interval since the last step (0 for the first), now at ``t`` */
static double clock_advance(Clock *c, double t) {
    double dt = c->has_t ? t - c->t : 0.0;
    c->t = t; c->has_t = 1;
    return dt;
}

static void clock_start(Clock *c, double t) {
    c->t = t; c->has_t = 1; c->started = 1;
}

typedef struct {  /* how both types begin: their getters of t and started are shared */
    PyObject_HEAD
    Clock clock;
} Clocked;

static PyObject *get_t(Clocked *self, void *c) {
    if (self->clock.has_t) return PyFloat_FromDouble(self->clock.t);
    Py_RETURN_NONE;
}

static PyObject *get_started(Clocked *self, void *c) {
    return PyBool_FromLong(self->clock.started);
}

/* ------------------------------------------------------------------ planar */

typedef struct {
    PyObject_HEAD
    Clock clock;
    double x, y;
} Planar;

static PyObject *Planar_restart(Planar *self, PyObject *const *args, Py_ssize_t nargs) {
    double a[3];
    if (read_args(args, nargs, 3, 3, a, "restart") < 0) return NULL;
    self->x = a[0]; self->y = a[1];
    clock_start(&self->clock, a[2]);
    Py_RETURN_NONE;
}

static PyObject *Planar_step(Planar *self, PyObject *const *args, Py_ssize_t nargs) {
    double a[5] = {0.0, 0.0, 0.0, 0.0, 0.0};
    if (read_args(args, nargs, 3, 5, a, "step") < 0) return NULL;
    double t = a[0], heading = a[1], u = a[2], v = a[3], r = a[4];
    if (!self->clock.started) Py_RETURN_NONE;
    double dt = clock_advance(&self->clock, t);
    if (dt <= 0.0 || dt > 5.0) Py_RETURN_NONE;
    /* kinematics.deadreckoning.planar_step from the start-of-step heading */
    double phi = heading - r * dt;
    double dphi = r * dt, half = 0.5 * dphi;
    double s = fabs(half) < 1e-9 ? dt : dt * sin(half) / half;
    double pm = phi + half, c = cos(pm), sn = sin(pm);
    self->x = self->x + s * (u * c - v * sn);
    self->y = self->y + s * (u * sn + v * c);
    Py_RETURN_NONE;
}


_Static_assert(offsetof(Planar, clock) == offsetof(Clocked, clock), "Planar begins as Clocked");

static PyMethodDef Planar_methods[] = {
    {"restart", (PyCFunction)(void (*)(void))Planar_restart, METH_FASTCALL,
     "restart(north, east, t): at a known position (m) at time t (s)"},
    {"step", (PyCFunction)(void (*)(void))Planar_step, METH_FASTCALL,
     "step(t, heading, u, v=0.0, yaw_rate=0.0): advance to t (s) with heading (rad), "
     "speeds (m/s) and yaw rate (rad/s) at t"},
    {NULL}
};

static PyMemberDef Planar_members[] = {
    {"x", T_DOUBLE, offsetof(Planar, x), 0, "north (m)"},
    {"y", T_DOUBLE, offsetof(Planar, y), 0, "east (m)"},
    {NULL}
};

static PyGetSetDef Planar_getset[] = {
    {"t", (getter)get_t, NULL, "time of the last step (s), or None", NULL},
    {"started", (getter)get_started, NULL, "restarted at least once", NULL},
    {NULL}
};

static PyTypeObject PlanarType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "mavkin.kinematics._navigation.Planar",
    .tp_doc = "The planar dead reckoner (kinematics.navigation.PlanarDeadReckoner), compiled.",
    .tp_basicsize = sizeof(Planar),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_new = PyType_GenericNew,
    .tp_methods = Planar_methods,
    .tp_members = Planar_members,
    .tp_getset = Planar_getset,
};

/* --------------------------------------------------------------- strapdown */

typedef struct {
    PyObject_HEAD
    Clock clock;
    double p[3], v[3], bias[3], a_prev[3];
    int has_prev;
    /* the settings' gains, read once: the reference reads the same object each time */
    double k_pos, k_vel, k_pos_vel, k_bias, gravity, max_dt;
    PyObject *settings;
} Strapdown;

_Static_assert(offsetof(Strapdown, clock) == offsetof(Clocked, clock),
               "Strapdown begins as Clocked");

static int read_setting(PyObject *s, const char *name, double *out) {
    PyObject *o = PyObject_GetAttrString(s, name);
    if (!o) return -1;
    *out = PyFloat_AsDouble(o);
    Py_DECREF(o);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

static int Strapdown_init(Strapdown *self, PyObject *args, PyObject *kwds) {
    static char *kwlist[] = {"settings", NULL};
    PyObject *s;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O", kwlist, &s)) return -1;
    if (read_setting(s, "k_pos", &self->k_pos) < 0 || read_setting(s, "k_vel", &self->k_vel) < 0
        || read_setting(s, "k_pos_vel", &self->k_pos_vel) < 0
        || read_setting(s, "k_bias", &self->k_bias) < 0
        || read_setting(s, "gravity", &self->gravity) < 0
        || read_setting(s, "max_dt", &self->max_dt) < 0)
        return -1;
    Py_INCREF(s);
    Py_XSETREF(self->settings, s);
    for (int i = 0; i < 3; i++) self->p[i] = self->v[i] = self->bias[i] = 0.0;
    self->has_prev = 0;
    self->clock = (Clock){0.0, 0, 0};
    return 0;
}

static void Strapdown_dealloc(Strapdown *self) {
    PyObject_GC_UnTrack(self);
    Py_CLEAR(self->settings);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int Strapdown_traverse(Strapdown *self, visitproc visit, void *arg) {
    Py_VISIT(self->settings);
    return 0;
}

static int Strapdown_clear(Strapdown *self) {
    Py_CLEAR(self->settings);
    return 0;
}

static void strap_start(Strapdown *self, const double *p, const double *v, double t) {
    for (int i = 0; i < 3; i++) { self->p[i] = p[i]; self->v[i] = v[i]; }
    clock_start(&self->clock, t);
    self->has_prev = 0;
}

static PyObject *Strapdown_start(Strapdown *self, PyObject *const *args, Py_ssize_t nargs) {
    double p[3], v[3], t;
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "start(p, v, t) takes 3 arguments");
        return NULL;
    }
    if (kernel_read_floats(args[0], p, 3, "p") < 0 || kernel_read_floats(args[1], v, 3, "v") < 0)
        return NULL;
    t = PyFloat_AsDouble(args[2]);
    if (t == -1.0 && PyErr_Occurred()) return NULL;
    strap_start(self, p, v, t);
    Py_RETURN_NONE;
}

static PyObject *Strapdown_step(Strapdown *self, PyObject *const *args, Py_ssize_t nargs) {
    double q[4], f[3];
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "step(t, q, f_b) takes 3 arguments");
        return NULL;
    }
    double t = PyFloat_AsDouble(args[0]);
    if (t == -1.0 && PyErr_Occurred()) return NULL;
    if (!self->clock.started) Py_RETURN_NONE;
    if (kernel_read_floats(args[1], q, 4, "q") < 0 || kernel_read_floats(args[2], f, 3, "f_b") < 0)
        return NULL;
    double dt = clock_advance(&self->clock, t);
    double w = q[0], x = q[1], y = q[2], z = q[3], fx = f[0], fy = f[1], fz = f[2];
    /* a_N = [NB] f_B + g - bias; [NB] = [BN]^T */
    double ax = (w * w + x * x - y * y - z * z) * fx + 2 * (x * y - w * z) * fy
                + 2 * (x * z + w * y) * fz;
    double ay = 2 * (x * y + w * z) * fx + (w * w - x * x + y * y - z * z) * fy
                + 2 * (y * z - w * x) * fz;
    double az = 2 * (x * z - w * y) * fx + 2 * (y * z + w * x) * fy
                + (w * w - x * x - y * y + z * z) * fz;
    double a[3] = {ax - self->bias[0], ay - self->bias[1], az + self->gravity - self->bias[2]};
    if (dt <= 0.0 || dt > self->max_dt) {
        for (int i = 0; i < 3; i++) self->a_prev[i] = a[i];
        self->has_prev = 1;
        Py_RETURN_NONE;
    }
    double ap[3];
    for (int i = 0; i < 3; i++) {
        ap[i] = self->has_prev ? self->a_prev[i] : a[i];
        self->a_prev[i] = a[i];
    }
    self->has_prev = 1;
    for (int i = 0; i < 3; i++) {
        double vn = self->v[i] + 0.5 * (a[i] + ap[i]) * dt;
        self->p[i] = self->p[i] + 0.5 * (self->v[i] + vn) * dt;
        self->v[i] = vn;
    }
    Py_RETURN_NONE;
}

static PyObject *Strapdown_correct(Strapdown *self, PyObject *const *args, Py_ssize_t nargs) {
    double pf[3], vf[3];
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "correct(p_fix, v_fix, dt_since_last) takes 3 arguments");
        return NULL;
    }
    int has_v = args[1] != Py_None;
    if (kernel_read_floats(args[0], pf, 3, "p_fix") < 0
        || (has_v && kernel_read_floats(args[1], vf, 3, "v_fix") < 0))
        return NULL;
    if (!self->clock.started) {
        double zero[3] = {0.0, 0.0, 0.0};
        /* the reference's ``self.t or 0.0``: never started is never stepped, no time yet */
        strap_start(self, pf, has_v ? vf : zero, 0.0);
        Py_RETURN_NONE;
    }
    for (int i = 0; i < 3; i++) {
        double e = pf[i] - self->p[i];
        self->p[i] = self->p[i] + self->k_pos * e;
        self->v[i] = self->v[i] + self->k_pos_vel * e;
        self->bias[i] = self->bias[i] - self->k_bias * e;
        if (has_v) self->v[i] = self->v[i] + self->k_vel * (vf[i] - self->v[i]);
    }
    Py_RETURN_NONE;
}

static PyObject *Strapdown_get_p(Strapdown *self, void *c) { return kernel_floats(self->p, 3, 0); }
static PyObject *Strapdown_get_v(Strapdown *self, void *c) { return kernel_floats(self->v, 3, 0); }
static PyObject *Strapdown_get_bias(Strapdown *self, void *c) {
    return kernel_floats(self->bias, 3, 0);
}

static PyMethodDef Strapdown_methods[] = {
    {"start", (PyCFunction)(void (*)(void))Strapdown_start, METH_FASTCALL,
     "start(p, v, t): at NED position p (m) and velocity v (m/s) at time t (s)"},
    {"step", (PyCFunction)(void (*)(void))Strapdown_step, METH_FASTCALL,
     "step(t, q, f_b): advance to t (s) with attitude q ([NB] = R(q)) and specific force "
     "f_b (m/s^2)"},
    {"correct", (PyCFunction)(void (*)(void))Strapdown_correct, METH_FASTCALL,
     "correct(p_fix, v_fix, dt_since_last): blend in a GPS fix (NED; v_fix may be None)"},
    {NULL}
};

static PyMemberDef Strapdown_members[] = {
    {"settings", T_OBJECT, offsetof(Strapdown, settings), READONLY,
     "the StrapdownSettings its gains were read from"},
    {NULL}
};

static PyGetSetDef Strapdown_getset[] = {
    {"p", (getter)Strapdown_get_p, NULL, "NED position (m), a new list", NULL},
    {"v", (getter)Strapdown_get_v, NULL, "NED velocity (m/s), a new list", NULL},
    {"bias", (getter)Strapdown_get_bias, NULL, "NED acceleration bias (m/s^2), a new list", NULL},
    {"t", (getter)get_t, NULL, "time of the last step (s), or None", NULL},
    {"started", (getter)get_started, NULL, "started at least once", NULL},
    {NULL}
};

static PyTypeObject StrapdownType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "mavkin.kinematics._navigation.Strapdown",
    .tp_doc = "The GPS-aided strapdown (kinematics.navigation.StrapdownNavigator), compiled.",
    .tp_basicsize = sizeof(Strapdown),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Strapdown_init,
    .tp_dealloc = (destructor)Strapdown_dealloc,
    .tp_traverse = (traverseproc)Strapdown_traverse,
    .tp_clear = (inquiry)Strapdown_clear,
    .tp_methods = Strapdown_methods,
    .tp_members = Strapdown_members,
    .tp_getset = Strapdown_getset,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_navigation",
    "The per-sample dead reckoning in C (see mavkin.kinematics.navigation).", -1, NULL,
};

PyMODINIT_FUNC PyInit__navigation(void) {
    PyObject *m = kernel_module(&module, &PlanarType, "Planar");
    if (m && kernel_add_type(m, &StrapdownType, "Strapdown") < 0) Py_CLEAR(m);
    return m;
}
