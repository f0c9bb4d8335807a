/* The accelerometer-bias Kalman filter's arithmetic in C: mavkin.kinematics.accelbias_kf
 * is the reference, operation for operation (built with -ffp-contract=off), so that the
 * compiled filter's numbers are the reference's to the bit.
 *
 * propagate(x, P, M, dphi, q_phi, walk_a, walk_g) and
 * measure(x, P, M, measured, expected, applied, noise_var, gate, hold) -> (nis, excess)
 * change the lists x (9 floats) and P (81, row-major) in place; see the reference for
 * the frames, units and meaning.
 */
#include "_kernel.h"

/* a list of n floats into v */
static int read_list(PyObject *obj, double *v, Py_ssize_t n, const char *what) {
    if (!PyList_CheckExact(obj) || PyList_GET_SIZE(obj) != n) {
        PyErr_Format(PyExc_TypeError, "%s must be a list of %zd floats", what, n);
        return -1;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        v[i] = PyFloat_AsDouble(PyList_GET_ITEM(obj, i));
        if (v[i] == -1.0 && PyErr_Occurred()) return -1;
    }
    return 0;
}

/* v back into the list (of the size read_list checked) */
static int write_list(PyObject *obj, const double *v, Py_ssize_t n) {
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *f = PyFloat_FromDouble(v[i]);
        if (!f) return -1;
        PyList_SetItem(obj, i, f); /* steals f, drops the old item */
    }
    return 0;
}

static PyObject *propagate(PyObject *mod, PyObject *args) {
    PyObject *xo, *Po, *Mo, *dphio;
    double q_phi, walk_a, walk_g, x[9], P[81], M[9], dphi[3];
    if (!PyArg_ParseTuple(args, "OOOOddd", &xo, &Po, &Mo, &dphio, &q_phi, &walk_a, &walk_g))
        return NULL;
    if (read_list(xo, x, 9, "x") < 0 || read_list(Po, P, 81, "P") < 0 ||
        kernel_read_floats(Mo, M, 9, "M") < 0 || kernel_read_floats(dphio, dphi, 3, "dphi") < 0)
        return NULL;
    double m0 = M[0], m1 = M[1], m2 = M[2], m3 = M[3], m4 = M[4], m5 = M[5], m6 = M[6],
           m7 = M[7], m8 = M[8];
    x[0] += dphi[0];
    x[1] += dphi[1];
    x[2] += dphi[2];
    double g0 = x[6], g1 = x[7], g2 = x[8];
    x[0] += m0 * g0 + m1 * g1 + m2 * g2;
    x[1] += m3 * g0 + m4 * g1 + m5 * g2;
    x[2] += m6 * g0 + m7 * g1 + m8 * g2;
    for (int j = 0; j < 9; j++) {
        double a = P[54 + j], b = P[63 + j], c = P[72 + j];
        P[j] += m0 * a + m1 * b + m2 * c;
        P[9 + j] += m3 * a + m4 * b + m5 * c;
        P[18 + j] += m6 * a + m7 * b + m8 * c;
    }
    for (int i = 0; i < 81; i += 9) {
        double a = P[i + 6], b = P[i + 7], c = P[i + 8];
        P[i] += a * m0 + b * m1 + c * m2;
        P[i + 1] += a * m3 + b * m4 + c * m5;
        P[i + 2] += a * m6 + b * m7 + c * m8;
    }
    P[0] += q_phi; P[10] += q_phi; P[20] += q_phi;
    P[30] += walk_a; P[40] += walk_a; P[50] += walk_a;
    P[60] += walk_g; P[70] += walk_g; P[80] += walk_g;
    if (write_list(xo, x, 9) < 0 || write_list(Po, P, 81) < 0) return NULL;
    Py_RETURN_NONE;
}

/* the reference's P = (I - K H) P (I - K H)^T + noise_var K K^T */
static void joseph(double *P, double K[9][3], const int hc[3][5], const double hw[3][5],
                   double noise_var) {
    double H[3][9] = {{0}}, ikh[81], tmp[81];
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 5; k++) H[i][hc[i][k]] = hw[i][k];
    for (int a = 0; a < 9; a++)
        for (int b = 0; b < 9; b++) {
            double kh = K[a][0] * H[0][b] + K[a][1] * H[1][b] + K[a][2] * H[2][b];
            ikh[9 * a + b] = (a == b ? 1.0 : 0.0) - kh;
        }
    for (int a = 0; a < 9; a++)
        for (int b = 0; b < 9; b++) {
            double s = 0.0;
            for (int c = 0; c < 9; c++) s += ikh[9 * a + c] * P[9 * c + b];
            tmp[9 * a + b] = s;
        }
    for (int a = 0; a < 9; a++)
        for (int b = 0; b < 9; b++) {
            double s = 0.0;
            for (int c = 0; c < 9; c++) s += tmp[9 * a + c] * ikh[9 * b + c];
            P[9 * a + b] =
                s + noise_var * (K[a][0] * K[b][0] + K[a][1] * K[b][1] + K[a][2] * K[b][2]);
        }
}

static PyObject *measure(PyObject *mod, PyObject *args) {
    PyObject *xo, *Po, *Mo, *mo, *eo, *ao;
    double noise_var, gate, x[9], P[81], M[9], meas[3], e[3], ap[3];
    int hold;
    if (!PyArg_ParseTuple(args, "OOOOOOddp", &xo, &Po, &Mo, &mo, &eo, &ao, &noise_var, &gate,
                          &hold))
        return NULL;
    if (read_list(xo, x, 9, "x") < 0 || read_list(Po, P, 81, "P") < 0 ||
        kernel_read_floats(Mo, M, 9, "M") < 0 || kernel_read_floats(mo, meas, 3, "measured") < 0 ||
        kernel_read_floats(eo, e, 3, "expected") < 0 ||
        kernel_read_floats(ao, ap, 3, "applied") < 0)
        return NULL;
    double m0 = M[0], m1 = M[1], m2 = M[2], m3 = M[3], m4 = M[4], m5 = M[5], m6 = M[6],
           m7 = M[7], m8 = M[8];
    double e0 = e[0], e1 = e[1], e2 = e[2], a0 = ap[0], a1 = ap[1], a2 = ap[2];
    double r[3];
    r[0] = (meas[0] - e0) + (m0 * a0 + m1 * a1 + m2 * a2);
    r[1] = (meas[1] - e1) + (m3 * a0 + m4 * a1 + m5 * a2);
    r[2] = (meas[2] - e2) + (m6 * a0 + m7 * a1 + m8 * a2);
    static const int hc[3][5] = {{1, 2, 3, 4, 5}, {0, 2, 3, 4, 5}, {0, 1, 3, 4, 5}};
    const double hw[3][5] = {
        {e2, -e1, m0, m1, m2}, {-e2, e0, m3, m4, m5}, {e1, -e0, m6, m7, m8}};
    double y[3], HP[3][9], hph[3][3];
    for (int i = 0; i < 3; i++) {
        double s = 0.0;
        for (int k = 0; k < 5; k++) s += hw[i][k] * x[hc[i][k]];
        y[i] = r[i] - s;
    }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 9; j++) {
            double s = 0.0;
            for (int k = 0; k < 5; k++) s += hw[i][k] * P[9 * hc[i][k] + j];
            HP[i][j] = s;
        }
    for (int i = 0; i < 3; i++)
        for (int h = 0; h < 3; h++) {
            double s = 0.0;
            for (int k = 0; k < 5; k++) s += hw[h][k] * HP[i][hc[h][k]];
            hph[i][h] = s;
        }
    double s00 = hph[0][0] + noise_var, s01 = hph[0][1], s02 = hph[0][2];
    double s11 = hph[1][1] + noise_var, s12 = hph[1][2], s22 = hph[2][2] + noise_var;
    double A = s11 * s22 - s12 * s12, B = s02 * s12 - s01 * s22, C = s01 * s12 - s02 * s11;
    double det = s00 * A + s01 * B + s02 * C;
    double E = s00 * s22 - s02 * s02, F = s01 * s02 - s00 * s12, I_ = s00 * s11 - s01 * s01;
    if (det == 0.0) {
        PyErr_SetString(PyExc_ZeroDivisionError, "float division by zero");
        return NULL; /* as the reference's A / det would */
    }
    double Si[3][3] = {
        {A / det, B / det, C / det}, {B / det, E / det, F / det}, {C / det, F / det, I_ / det}};
    double y0 = y[0], y1 = y[1], y2 = y[2], u[3];
    for (int k = 0; k < 3; k++) u[k] = y0 * Si[0][k] + y1 * Si[1][k] + y2 * Si[2][k];
    double nis = u[0] * y0 + u[1] * y1 + u[2] * y2;
    if (nis > gate) return Py_BuildValue("(dO)", nis, Py_None);
    double K[9][3];
    for (int j = 0; j < 9; j++)
        for (int i = 0; i < 3; i++)
            K[j][i] = Si[i][0] * HP[0][j] + Si[i][1] * HP[1][j] + Si[i][2] * HP[2][j];
    if (hold)
        for (int j = 3; j < 6; j++) K[j][0] = K[j][1] = K[j][2] = 0.0;
    for (int j = 0; j < 9; j++) x[j] += K[j][0] * y0 + K[j][1] * y1 + K[j][2] * y2;
    if (hold) {
        joseph(P, K, hc, hw, noise_var);
    } else {
        for (int a = 0; a < 9; a++)
            for (int b = 0; b < 9; b++)
                P[9 * a + b] -= K[a][0] * HP[0][b] + K[a][1] * HP[1][b] + K[a][2] * HP[2][b];
    }
    for (int a = 0; a < 9; a++)
        for (int b = a + 1; b < 9; b++) {
            double v = (P[9 * a + b] + P[9 * b + a]) * 0.5;
            P[9 * a + b] = P[9 * b + a] = v;
        }
    double trace = hph[0][0] + hph[1][1] + hph[2][2];
    double excess = (y0 * y0 + y1 * y1 + y2 * y2) - trace;
    if (write_list(xo, x, 9) < 0 || write_list(Po, P, 81) < 0) return NULL;
    return Py_BuildValue("(dd)", nis, excess);
}

static PyMethodDef methods[] = {
    {"propagate", propagate, METH_VARARGS,
     "propagate(x, P, M, dphi, q_phi, walk_a, walk_g): accelbias_kf.propagate in C."},
    {"measure", measure, METH_VARARGS,
     "measure(x, P, M, measured, expected, applied, noise_var, gate, hold) -> (nis, excess "
     "or None): accelbias_kf.measure in C."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_accelbias",
    "The accelerometer-bias Kalman filter's arithmetic in C (see "
    "mavkin.kinematics.accelbias_kf).",
    -1, methods,
};

PyMODINIT_FUNC PyInit__accelbias(void) { return PyModule_Create(&module); }
