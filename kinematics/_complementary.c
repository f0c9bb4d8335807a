/* The per-sample update of mavkin.kinematics.complementary.ComplementaryFilter, compiled.
 *
 * ComplementaryFilter.update (with the parts of CompassHeading, CompassGuard,
 * CompassDelay, AccelReference and AccelBias that run every sample) in one C call.
 * The Python filter is the reference: this is the same arithmetic, operation for
 * operation and in the same order, built with -ffp-contract=off (a fused multiply-add
 * rounds once where Python rounds twice) and calling the same libm, so that the two
 * agree to the last bit; tests/test_complementary_compiled.py holds them to each other.
 *
 * What happens once in a while stays in Python: alignment from the sensors, GPS
 * velocity matching and the accelerometer-bias Kalman update (numpy). The Python side
 * (mavkin.kinematics.complementary_compiled) reads and writes this kernel's state
 * through its attributes, and the kernel writes the filter's named diagnostics onto the
 * Python ComplementaryDiagnostics object. Settings are read when the kernel is made,
 * except the declination, which the pipeline changes while it runs.
 *
 * Frames: body FRD, navigation NED, [NB] = R(q), quaternions scalar first; rad, s, m/s^2.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <structmember.h>

#include "_kernel.h"

#define G 9.80665           /* kinematics.deadreckoning.STANDARD_GRAVITY */
#define SPIN_SHARE 0.003    /* kinematics.accelbias._SPIN_SHARE */

/* what update returns to the Python side for the rare paths */
#define CODE_OK 0
#define CODE_UNALIGNED 1  /* not aligned yet: the Python side gathers the alignment */
#define CODE_GAP 2        /* a long gap: the Python side tells the bias estimate */

typedef struct {
    PyObject_HEAD
    /* ---- settings (ComplementarySettings), read at construction */
    double kp, ki, kp_heading, ki_heading, init_seconds, init_kp, accel_rejection;
    double turn_rate_rejection, bias_limit, gps_heading_min_speed;
    int use_gps_course, use_centripetal;
    int mag_delay_given;
    double mag_delay, mag_delay_min_turn, mag_delay_tau, mag_delay_max, mag_max_pitch;
    double mag_reject, mag_dip_reject, mag_norm_rate, mag_gate, mag_gate_gps_s;
    double mag_gate_timeout, max_dt, kp_gps, init_kp_gps, gps_valid_s, bias_hold_weight;
    double quality_tau, lp_tau, norm_tau, norm_sigma;
    PyObject *settings;       /* for the declination */
    /* ---- the filter */
    double q[4], bias[3];
    PyObject *q_list;         /* the list the Python side reads as filter.q */
    PyObject *bias_list;      /* filter.bias */
    int have_t, have_t0;
    double t, t0;
    int have_gprev;
    double gprev[3];
    int have_mag;
    double gps_he_t, gps_he_mean;
    int have_e_gps;
    double e_gps[3], e_gps_t, e_gps_w;
    double dt;
    /* ---- AccelReference */
    int have_f, have_aprev;
    double f[3], mean, fast, a_var, g_var, aprev[3];
    /* ---- CompassGuard */
    int have_norm;
    double norm, dip, deviation, gated_s;
    /* ---- CompassDelay */
    double lag_delay, lag_n, lag_r, lag_h, lag_hr, lag_rr;
    /* ---- AccelBias, its per-sample part */
    int ab_started;
    double applied[3];
    int have_raw_prev;
    double raw_gyro[3], raw_accel[3];
    long repeats;
    double dphi[3], gyro_var, spin;
    /* ---- diagnostics kept here, written to the Python object */
    long samples, long_gaps, accel_ignored_count, mag_rejected_count, mag_gated_count;
    int aligned, vm_started;  /* diag.aligned and VelocityMatch.started, once seen set */
    PyObject *diag;           /* ComplementaryDiagnostics */
    PyObject *vm;             /* VelocityMatch: its history, once it has started */
    PyObject *hist_append;
    PyObject *on_unaligned;   /* callables of the Python side for the rare paths */
    PyObject *on_gap;
} Kernel;

/* interned names */
static PyObject *s_aligned, *s_prev, *s_declination, *s_samples, *s_mag_deviation;
static PyObject *s_mag_norm, *s_mag_rejected, *s_mag_rejected_count, *s_long_gaps;
static PyObject *s_initialising, *s_centripetal_corrected, *s_accel_noise, *s_gyro_noise;
static PyObject *s_accel_norm, *s_accel_weight, *s_accel_ignored, *s_tilt_source;
static PyObject *s_error_angle, *s_accel_ignored_count, *s_heading_source, *s_mag_delay;
static PyObject *s_mag_gated, *s_mag_gated_count, *s_heading_error, *s_bias_held, *s_bias;
static PyObject *v_gps_velocity, *v_accelerometer, *v_none, *v_mag, *v_gps;
static PyObject *math_hypot;

/* Python's math.hypot, not the C library's: its own algorithm, which can differ from
 * libm's in the last bit */
static int py_hypot(double a, double b, double *out) {
    PyObject *args[2] = {PyFloat_FromDouble(a), PyFloat_FromDouble(b)};
    PyObject *r = (args[0] && args[1]) ? PyObject_Vectorcall(math_hypot, args, 2, NULL) : NULL;
    Py_XDECREF(args[0]);
    Py_XDECREF(args[1]);
    if (!r) return -1;
    *out = PyFloat_AsDouble(r);
    Py_DECREF(r);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

/* Python's min(a, b) and max(a, b) of two floats: the first unless the second is less
 * (greater) */
static inline double py_min(double a, double b) { return b < a ? b : a; }
static inline double py_max(double a, double b) { return b > a ? b : a; }
static inline double clip1(double v) { return py_max(-1.0, py_min(1.0, v)); }
static inline double sq(double v) { return pow(v, 2.0); } /* Python's v ** 2 */
static inline double wrap_pi(double a) { return remainder(a, 2.0 * M_PI); }

static void nav_to_body(const double *q, const double *v, double *o) {
    double w = q[0], x = q[1], y = q[2], z = q[3], n = v[0], e = v[1], d = v[2];
    o[0] = (w * w + x * x - y * y - z * z) * n + 2.0 * (x * y + w * z) * e + 2.0 * (x * z - w * y) * d;
    o[1] = 2.0 * (x * y - w * z) * n + (w * w - x * x + y * y - z * z) * e + 2.0 * (y * z + w * x) * d;
    o[2] = 2.0 * (x * z + w * y) * n + 2.0 * (y * z - w * x) * e + (w * w - x * x - y * y + z * z) * d;
}

static void body_to_nav(const double *q, const double *v, double *o) {
    double w = q[0], x = q[1], y = q[2], z = q[3], a = v[0], b = v[1], c = v[2];
    o[0] = (w * w + x * x - y * y - z * z) * a + 2.0 * (x * y - w * z) * b + 2.0 * (x * z + w * y) * c;
    o[1] = 2.0 * (x * y + w * z) * a + (w * w - x * x + y * y - z * z) * b + 2.0 * (y * z - w * x) * c;
    o[2] = 2.0 * (x * z - w * y) * a + 2.0 * (y * z + w * x) * b + (w * w - x * x - y * y + z * z) * c;
}

/* ------------------------------------------------------------------ conversions */

static int read3(PyObject *obj, double *v, const char *what) {
    return kernel_read_floats(obj, v, 3, what);
}
static int read4(PyObject *obj, double *v) { return kernel_read_floats(obj, v, 4, "q"); }
static PyObject *list_of(const double *v, int n) { return kernel_floats(v, n, 0); }
static PyObject *tuple_of(const double *v, int n) { return kernel_floats(v, n, 1); }

/* diag.<name> = value (stolen) */
static int set_obj(PyObject *diag, PyObject *name, PyObject *value) {
    if (!value) return -1;
    int r = PyObject_SetAttr(diag, name, value);
    Py_DECREF(value);
    return r;
}
#define SET_F(name, v) if (set_obj(self->diag, name, PyFloat_FromDouble(v)) < 0) return -1
#define SET_L(name, v) if (set_obj(self->diag, name, PyLong_FromLong(v)) < 0) return -1
#define SET_B(name, v) if (PyObject_SetAttr(self->diag, name, (v) ? Py_True : Py_False) < 0) return -1
#define SET_O(name, v) if (PyObject_SetAttr(self->diag, name, v) < 0) return -1

static int read_setting(PyObject *st, const char *name, double *out) {
    PyObject *v = PyObject_GetAttrString(st, name);
    if (!v) return -1;
    *out = PyFloat_AsDouble(v);
    Py_DECREF(v);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

static int read_flag(PyObject *st, const char *name, int *out) {
    PyObject *v = PyObject_GetAttrString(st, name);
    if (!v) return -1;
    *out = PyObject_IsTrue(v);
    Py_DECREF(v);
    return *out < 0 ? -1 : 0;
}

/* ------------------------------------------------------------------ the parts */

/* CompassGuard.check: 1 when the field is disturbed */
static int guard_check(Kernel *self, const double *mag, const double *q, int aligned) {
    double m = sqrt(mag[0] * mag[0] + mag[1] * mag[1] + mag[2] * mag[2]);
    if (m <= 0.0) return 0;
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double down = (mag[0] * 2.0 * (x * z - w * y) + mag[1] * 2.0 * (y * z + w * x)
                   + mag[2] * (w * w - x * x - y * y + z * z));
    double dip = asin(clip1(down / m));
    if (!self->have_norm || !aligned) {
        self->have_norm = 1;
        self->norm = m; self->dip = dip; self->deviation = 0.0;
        return 0;
    }
    double dev = fabs(m / self->norm - 1.0);
    double ddip = fabs(dip - self->dip);
    self->deviation = dev;
    if (dev < 0.5 * self->mag_reject && ddip < 0.5 * self->mag_dip_reject) {
        self->norm += self->mag_norm_rate * (m - self->norm);
        self->dip += self->mag_norm_rate * (dip - self->dip);
    }
    return dev > self->mag_reject || ddip > self->mag_dip_reject;
}

/* CompassGuard.gate: 1 while the heading error is not to be followed */
static int guard_gate(Kernel *self, double he, double dt, int initialising, int have_word,
                      double word) {
    if (initialising || fabs(he) <= self->mag_gate) {
        self->gated_s = 0.0;
        return 0;
    }
    self->gated_s += dt;
    if (have_word && word * he > 0.0) {
        if (fabs(word) >= 0.5 * self->mag_gate) return 0;
    }
    return self->gated_s < self->mag_gate_timeout;
}

/* CompassDelay.observe */
static void lag_observe(Kernel *self, double he, double rate, double dt) {
    if (dt <= 0.0) return;
    double k = dt < self->mag_delay_tau ? 1.0 - dt / self->mag_delay_tau : 0.0;
    double n = self->lag_n = k * self->lag_n + dt;
    double r = self->lag_r = k * self->lag_r + rate * dt;
    double h = self->lag_h = k * self->lag_h + he * dt;
    double hr = self->lag_hr = k * self->lag_hr + he * rate * dt;
    double rr = self->lag_rr = k * self->lag_rr + rate * rate * dt;
    double var = rr - r * r / n;
    if (var >= self->mag_delay_min_turn) {
        double d = (r * h / n - hr) / var;
        self->lag_delay = d < 0.0 ? 0.0 : (d > self->mag_delay_max ? self->mag_delay_max : d);
    }
}

/* CompassHeading.error: 1 and *he_out when there is a heading error to follow, 0 when
 * not, -1 on a Python error */
static int compass_error(Kernel *self, const double *mag, const double *q, double rate,
                         double dt, int initialising, int have_word, double word,
                         double *he_out) {
    double roll, pitch, ours;
    kernel_to_attitude(q[0], q[1], q[2], q[3], &roll, &pitch, &ours);
    if (fabs(pitch) >= self->mag_max_pitch) return 0;
    /* CompassHeading.yaw, the declination as the pipeline has it now */
    PyObject *dv = PyObject_GetAttr(self->settings, s_declination);
    if (!dv) return -1;
    double decl = PyFloat_AsDouble(dv);
    Py_DECREF(dv);
    if (decl == -1.0 && PyErr_Occurred()) return -1;
    double cr = cos(roll), sr = sin(roll), cp = cos(pitch), sp = sin(pitch);
    double hx = mag[0] * cp + mag[1] * sr * sp + mag[2] * cr * sp;
    double hy = mag[1] * cr - mag[2] * sr;
    double yaw = wrap_pi(atan2(-hy, hx) + decl);
    double he = wrap_pi(yaw - ours - rate * dt);
    SET_O(s_heading_source, v_mag);
    double delay;
    if (!self->mag_delay_given) {
        if (!initialising && fabs(he) <= self->mag_gate) lag_observe(self, he, rate, dt);
        delay = self->lag_delay;
    } else {
        delay = self->mag_delay;
    }
    SET_F(s_mag_delay, delay);
    he += rate * delay;
    int gated = guard_gate(self, he, dt, initialising, have_word, word);
    SET_B(s_mag_gated, gated);
    if (gated) {
        self->mag_gated_count += 1;
        SET_L(s_mag_gated_count, self->mag_gated_count);
        return 0;
    }
    *he_out = he;
    return 1;
}

/* AccelReference.update: out = (fx, fy, fz, |f|, weight, hold) */
static void reference_update(Kernel *self, double dt, const double *accel, const double *gyro,
                             const double *gyro_prev, const double *f, double *out) {
    double alpha = py_min(1.0, dt / self->quality_tau);
    if (self->have_aprev) {
        const double *ap = self->aprev;
        double da = sq(accel[0] - ap[0]) + sq(accel[1] - ap[1]) + sq(accel[2] - ap[2]);
        const double *gp = gyro_prev ? gyro_prev : gyro;
        double dg = sq(gyro[0] - gp[0]) + sq(gyro[1] - gp[1]) + sq(gyro[2] - gp[2]);
        self->a_var += alpha * (da / 6.0 - self->a_var);
        self->g_var += alpha * (dg / 6.0 - self->g_var);
    }
    self->have_aprev = 1;
    self->aprev[0] = accel[0]; self->aprev[1] = accel[1]; self->aprev[2] = accel[2];
    double *fl = self->f;
    if (!self->have_f) {
        self->have_f = 1;
        fl[0] = f[0]; fl[1] = f[1]; fl[2] = f[2];
    } else {
        double beta = py_min(1.0, dt / self->lp_tau);
        fl[0] += beta * (f[0] - fl[0]);
        fl[1] += beta * (f[1] - fl[1]);
        fl[2] += beta * (f[2] - fl[2]);
    }
    double fx = fl[0], fy = fl[1], fz = fl[2];
    double fn = sqrt(fx * fx + fy * fy + fz * fz);
    self->mean += py_min(1.0, dt / self->norm_tau) * (fn - self->mean);
    self->fast += alpha * (fn - self->fast);
    double dev = (self->mean / G - 1.0) / self->norm_sigma;
    double weight = exp(-0.5 * dev * dev);
    dev = (self->fast / G - 1.0) / self->norm_sigma;
    double hold = py_min(weight, exp(-0.5 * dev * dev));
    out[0] = fx; out[1] = fy; out[2] = fz; out[3] = fn; out[4] = weight; out[5] = hold;
}

/* AccelBias.compensate: accel less the bias applied; counts a stuck IMU */
static void bias_compensate(Kernel *self, const double *gyro, double *accel) {
    int same = self->have_raw_prev;
    for (int i = 0; same && i < 3; i++)
        same = gyro[i] == self->raw_gyro[i] && accel[i] == self->raw_accel[i];
    if (same) {
        self->repeats += 1;
    } else {
        self->repeats = 0;
        self->have_raw_prev = 1;
        for (int i = 0; i < 3; i++) {
            self->raw_gyro[i] = gyro[i];
            self->raw_accel[i] = accel[i];
        }
    }
    for (int i = 0; i < 3; i++) accel[i] = accel[i] - self->applied[i];
}

/* AccelBias.step */
static void bias_step(Kernel *self, const double *q, double cx, double cy, double cz,
                      double dt, double gyro_noise, double spin) {
    double c[3] = {cx, cy, cz}, n[3];
    body_to_nav(q, c, n);
    self->dphi[0] += n[0] * dt;
    self->dphi[1] += n[1] * dt;
    self->dphi[2] += n[2] * dt;
    double turned = SPIN_SHARE * spin * dt;
    self->gyro_var += gyro_noise * gyro_noise * dt * dt + turned * turned;
    if (spin > self->spin) self->spin = spin;
}

/* the state vector dst (n floats) and the list the Python side reads of it: ``obj`` when
 * the Python side gave one (it keeps the object it set, as the reference does), else a
 * new list of v */
static int set_vector(double *dst, PyObject **list, const double *v, int n, PyObject *obj) {
    PyObject *l = obj;
    if (l) Py_INCREF(l); else if (!(l = list_of(v, n))) return -1;
    for (int i = 0; i < n; i++) dst[i] = v[i];
    Py_XSETREF(*list, l);
    return 0;
}
#define set_q(self, v) set_vector((self)->q, &(self)->q_list, v, 4, NULL)
#define set_bias(self, v) set_vector((self)->bias, &(self)->bias_list, v, 3, NULL)

/* ------------------------------------------------------------------ update */

/* ComplementaryFilter.update from after its first line; the code for the Python side */
static int update(Kernel *self, double t, const double *gyro, double *accel, double *mag,
                  const double *vel, const double *acc) {
    self->samples += 1;
    SET_L(s_samples, self->samples);
    double *q = self->q;
    /* the Python side's alignment and align() set it, and nothing clears it (a new
     * alignment is a new filter): read until it is seen set */
    if (!self->aligned) {
        PyObject *a = PyObject_GetAttr(self->diag, s_aligned);
        if (!a) return -1;
        self->aligned = PyObject_IsTrue(a);
        Py_DECREF(a);
        if (self->aligned < 0) { self->aligned = 0; return -1; }
    }
    int aligned = self->aligned;
    if (mag) {
        self->have_mag = 1;
        int rejected = guard_check(self, mag, q, aligned);
        SET_F(s_mag_deviation, self->deviation);
        if (self->have_norm) {
            SET_F(s_mag_norm, self->norm);
        } else {
            SET_O(s_mag_norm, Py_None);
        }
        SET_B(s_mag_rejected, rejected);
        if (rejected) {
            self->mag_rejected_count += 1;
            SET_L(s_mag_rejected_count, self->mag_rejected_count);
            mag = NULL;
        }
    }
    if (!aligned) return CODE_UNALIGNED;
    if (!self->have_t0) { self->have_t0 = 1; self->t0 = t; }
    double dt = self->have_t ? t - self->t : 0.0;
    self->have_t = 1;
    self->t = t;
    double gx = gyro[0], gy = gyro[1], gz = gyro[2];
    if (dt <= 0.0 || dt > self->max_dt) {
        int code = CODE_OK;
        if (dt > self->max_dt) {
            self->long_gaps += 1;
            SET_L(s_long_gaps, self->long_gaps);
            code = CODE_GAP;
        }
        self->have_gprev = 1;
        self->gprev[0] = gx; self->gprev[1] = gy; self->gprev[2] = gz;
        return code;
    }
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double qs[4] = {w, x, y, z};
    double bx = self->bias[0], by = self->bias[1], bz = self->bias[2];
    self->dt = dt;
    if (self->ab_started) bias_compensate(self, gyro, accel);
    int initialising = t - self->t0 < self->init_seconds;
    SET_B(s_initialising, initialising);
    double kp = initialising ? self->init_kp : self->kp;

    double ux = -2.0 * (x * z - w * y);
    double uy = -2.0 * (y * z + w * x);
    double uz = -(w * w - x * x - y * y + z * z);

    double ex = 0.0, ey = 0.0, ez = 0.0;
    double ax = accel[0], ay = accel[1], az = accel[2];
    int centripetal = 0;
    int use_gps = self->have_e_gps && t - self->e_gps_t <= self->gps_valid_s;
    if (!use_gps && acc && self->use_centripetal) {
        double c[3];
        nav_to_body(qs, acc, c);
        ax -= c[0]; ay -= c[1]; az -= c[2];
        centripetal = 1;
    } else if (!use_gps && vel && self->use_centripetal) {
        double vb[3];
        nav_to_body(qs, vel, vb);
        double wx_ = gx - bx, wy_ = gy - by, wz_ = gz - bz;
        ax -= wy_ * vb[2] - wz_ * vb[1];
        ay -= wz_ * vb[0] - wx_ * vb[2];
        az -= wx_ * vb[1] - wy_ * vb[0];
        centripetal = 1;
    }
    SET_B(s_centripetal_corrected, centripetal);
    /* VelocityMatch.hist, from its first GPS velocity on (it never stops once started) */
    if (!self->vm_started) {
        PyObject *prev = PyObject_GetAttr(self->vm, s_prev);
        if (!prev) return -1;
        self->vm_started = prev != Py_None;
        Py_DECREF(prev);
    }
    if (self->vm_started) {
        double fnav[3];
        body_to_nav(qs, accel, fnav);
        PyObject *item = Py_BuildValue("(ddddO)", t, fnav[0] * dt, fnav[1] * dt, fnav[2] * dt,
                                       self->q_list);
        if (!item) return -1;
        PyObject *r = PyObject_CallOneArg(self->hist_append, item);
        Py_DECREF(item);
        if (!r) return -1;
        Py_DECREF(r);
    }
    double g3[3] = {gx, gy, gz}, fc[3] = {ax, ay, az}, ref[6];
    reference_update(self, dt, accel, g3, self->have_gprev ? self->gprev : NULL, fc, ref);
    ax = ref[0]; ay = ref[1]; az = ref[2];
    double fn = ref[3], w_acc = ref[4], w_hold = ref[5];
    double accel_noise = sqrt(self->a_var), gyro_noise = sqrt(self->g_var);
    SET_F(s_accel_noise, accel_noise);
    SET_F(s_gyro_noise, gyro_noise);
    SET_F(s_accel_norm, self->mean);
    double rate = sqrt(gx * gx + gy * gy + gz * gz), spin = rate;
    double ref_weight;
    if (use_gps) {
        kp = (initialising ? self->init_kp_gps : self->kp_gps) * self->e_gps_w;
        ref_weight = self->e_gps_w;
        SET_F(s_accel_weight, ref_weight);
        double e[3];
        nav_to_body(qs, self->e_gps, e);
        ex = e[0]; ey = e[1]; ez = e[2];
        SET_B(s_accel_ignored, 0);
        SET_O(s_tilt_source, v_gps_velocity);
        double h;
        if (py_hypot(self->e_gps[0], self->e_gps[1], &h) < 0) return -1;
        SET_F(s_error_angle, asin(py_min(1.0, h)));
    } else if (fn > 0.0 && fabs(fn - G) <= self->accel_rejection * G
               && rate <= self->turn_rate_rejection) {
        double mx_ = ax / fn, my_ = ay / fn, mz_ = az / fn;
        ex = my_ * uz - mz_ * uy;
        ey = mz_ * ux - mx_ * uz;
        ez = mx_ * uy - my_ * ux;
        SET_B(s_accel_ignored, 0);
        SET_O(s_tilt_source, v_accelerometer);
        kp *= w_acc;
        SET_F(s_accel_weight, w_acc);
        ref_weight = w_hold;
        SET_F(s_error_angle, atan2(sqrt(ex * ex + ey * ey + ez * ez),
                                   mx_ * ux + my_ * uy + mz_ * uz));
    } else {
        SET_B(s_accel_ignored, 1);
        SET_O(s_tilt_source, v_none);
        self->accel_ignored_count += 1;
        SET_L(s_accel_ignored_count, self->accel_ignored_count);
        ref_weight = 0.0;
        SET_F(s_accel_weight, 0.0);
    }

    /* heading: a rotation about the navigation down axis (in body: -u) */
    int have_he = 0;
    double he = 0.0, speed = 0.0;
    if (!mag && vel && self->use_gps_course && py_hypot(vel[0], vel[1], &speed) < 0) return -1;
    if (mag) {
        rate = -(ux * (gx - bx) + uy * (gy - by) + uz * (gz - bz));
        int fresh = t - self->gps_he_t <= self->mag_gate_gps_s;
        have_he = compass_error(self, mag, qs, rate, dt, initialising, fresh,
                                self->gps_he_mean, &he);
        if (have_he < 0) return -1;
    } else if (vel && self->use_gps_course && speed >= self->gps_heading_min_speed) {
        double course = atan2(vel[1], vel[0]);
        he = wrap_pi(course - kernel_yaw(w, x, y, z));
        have_he = 1;
        SET_O(s_heading_source, v_gps);
    }
    double k_h, ex_h, ey_h, ez_h;
    if (have_he) {
        SET_F(s_heading_error, he);
        k_h = (initialising ? self->init_kp : self->kp_heading) * he;
        ex_h = -ux * he; ey_h = -uy * he; ez_h = -uz * he;
    } else {
        k_h = 0.0;
        ex_h = ey_h = ez_h = 0.0;
    }

    /* bias (integral) and corrected rate */
    if (!initialising) {
        int held = ref_weight < self->bias_hold_weight;
        SET_B(s_bias_held, held);
        double ki = held ? 0.0 : self->ki, kih = self->ki_heading;
        bx -= (ki * ex + kih * ex_h) * dt;
        by -= (ki * ey + kih * ey_h) * dt;
        bz -= (ki * ez + kih * ez_h) * dt;
        double lim = self->bias_limit;
        if (fabs(bx) > lim || fabs(by) > lim || fabs(bz) > lim) {
            bx = py_min(lim, py_max(-lim, bx));
            by = py_min(lim, py_max(-lim, by));
            bz = py_min(lim, py_max(-lim, bz));
        }
        double b[3] = {bx, by, bz};
        if (set_bias(self, b) < 0) return -1;
    }
    double gpx = gx, gpy = gy, gpz = gz;
    if (self->have_gprev) { gpx = self->gprev[0]; gpy = self->gprev[1]; gpz = self->gprev[2]; }
    self->have_gprev = 1;
    self->gprev[0] = gx; self->gprev[1] = gy; self->gprev[2] = gz;
    double cx = 0.5 * (gx + gpx) - bx + kp * ex - k_h * ux;
    double cy = 0.5 * (gy + gpy) - by + kp * ey - k_h * uy;
    double cz = 0.5 * (gz + gpz) - bz + kp * ez - k_h * uz;
    if (self->ab_started)
        bias_step(self, qs, cx - 0.5 * (gx + gpx), cy - 0.5 * (gy + gpy), cz - 0.5 * (gz + gpz),
                  dt, gyro_noise, spin);
    double nq[4];
    kernel_quat_step(qs, cx, cy, cz, dt, nq);
    if (!(nq[0] >= 0)) { nq[0] = -nq[0]; nq[1] = -nq[1]; nq[2] = -nq[2]; nq[3] = -nq[3]; }
    if (set_q(self, nq) < 0) return -1;
    double b3[3] = {bx, by, bz};
    if (set_obj(self->diag, s_bias, tuple_of(b3, 3)) < 0) return -1;
    return CODE_OK;
}

/* update(t, gyro, accel, mag=None, vel_ned=None, acc_ned=None) -> the diagnostics */
static PyObject *Kernel_update(Kernel *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs < 3 || nargs > 6) {
        PyErr_SetString(PyExc_TypeError, "update(t, gyro, accel, mag=None, vel_ned=None, acc_ned=None)");
        return NULL;
    }
    if (!self->diag) {
        PyErr_SetString(PyExc_RuntimeError, "the kernel is not bound to its filter");
        return NULL;
    }
    double t = PyFloat_AsDouble(args[0]);
    if (t == -1.0 && PyErr_Occurred()) return NULL;
    double gyro[3], accel[3], mag[3], vel[3], acc[3];
    if (read3(args[1], gyro, "gyro") < 0 || read3(args[2], accel, "accel") < 0) return NULL;
    PyObject *mo = nargs > 3 ? args[3] : Py_None;
    PyObject *vo = nargs > 4 ? args[4] : Py_None;
    PyObject *ao = nargs > 5 ? args[5] : Py_None;
    if (mo != Py_None && read3(mo, mag, "mag") < 0) return NULL;
    if (vo != Py_None && read3(vo, vel, "vel_ned") < 0) return NULL;
    if (ao != Py_None && read3(ao, acc, "acc_ned") < 0) return NULL;
    int code = update(self, t, gyro, accel, mo != Py_None ? mag : NULL,
                      vo != Py_None ? vel : NULL, ao != Py_None ? acc : NULL);
    if (code < 0) return NULL;
    if (code == CODE_UNALIGNED) {
        PyObject *r = PyObject_Vectorcall(self->on_unaligned, args, nargs, NULL);
        if (!r) return NULL;
        Py_DECREF(r);
    } else if (code == CODE_GAP) {
        PyObject *r = PyObject_CallNoArgs(self->on_gap);
        if (!r) return NULL;
        Py_DECREF(r);
    }
    Py_INCREF(self->diag);
    return self->diag;
}

/* ------------------------------------------------------------------ velocity matching */

static inline int as_double(PyObject *o, double *out) {
    if (PyFloat_CheckExact(o)) { *out = PyFloat_AS_DOUBLE(o); return 0; }
    *out = PyFloat_AsDouble(o);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

#define MAX_CANDS 64

/* scan_window(hist, t0, t, cands, oldest, mid) -> (sums, q_mid):
 * mavkin.kinematics.velocitymatch.scan_window, the same sums in the same order */
static PyObject *scan_window(PyObject *mod, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 6) {
        PyErr_SetString(PyExc_TypeError, "scan_window(hist, t0, t, cands, oldest, mid)");
        return NULL;
    }
    double t0, t, oldest, mid;
    if (as_double(args[1], &t0) < 0 || as_double(args[2], &t) < 0
        || as_double(args[4], &oldest) < 0 || as_double(args[5], &mid) < 0)
        return NULL;
    PyObject *cs = PySequence_Fast(args[3], "cands must be a sequence of floats");
    if (!cs) return NULL;
    Py_ssize_t nc = PySequence_Fast_GET_SIZE(cs);
    if (nc > MAX_CANDS) {
        Py_DECREF(cs);
        PyErr_SetString(PyExc_ValueError, "at most 64 candidate delays");
        return NULL;
    }
    double d[MAX_CANDS], sx[MAX_CANDS] = {0}, sy[MAX_CANDS] = {0}, sz[MAX_CANDS] = {0};
    double first[MAX_CANDS];
    long count[MAX_CANDS] = {0};
    for (Py_ssize_t k = 0; k < nc; k++) {
        if (as_double(PySequence_Fast_GET_ITEM(cs, k), &d[k]) < 0) { Py_DECREF(cs); return NULL; }
    }
    Py_DECREF(cs);
    PyObject *it = PyObject_CallMethod(args[0], "__reversed__", NULL);
    if (!it) return NULL;
    PyObject *q_mid = NULL, *item;
    while ((item = PyIter_Next(it))) {
        if (!PyTuple_Check(item) || PyTuple_GET_SIZE(item) != 5) {
            Py_DECREF(item);
            PyErr_SetString(PyExc_ValueError, "history items are (t, north, east, down, q)");
            goto fail;
        }
        double ts, ix, iy, iz;
        if (as_double(PyTuple_GET_ITEM(item, 0), &ts) < 0) { Py_DECREF(item); goto fail; }
        if (ts <= oldest) { Py_DECREF(item); break; }
        if (as_double(PyTuple_GET_ITEM(item, 1), &ix) < 0
            || as_double(PyTuple_GET_ITEM(item, 2), &iy) < 0
            || as_double(PyTuple_GET_ITEM(item, 3), &iz) < 0) {
            Py_DECREF(item);
            goto fail;
        }
        if (!q_mid && ts <= mid) {
            q_mid = PyTuple_GET_ITEM(item, 4);
            Py_INCREF(q_mid);
        }
        for (Py_ssize_t k = 0; k < nc; k++) {
            if (t0 - d[k] < ts && ts <= t - d[k]) {
                first[k] = ts;
                count[k] += 1;
                sx[k] += ix; sy[k] += iy; sz[k] += iz;
            }
        }
        Py_DECREF(item);
    }
    if (PyErr_Occurred()) goto fail;
    Py_DECREF(it);
    PyObject *sums = PyList_New(nc);
    if (!sums) { Py_XDECREF(q_mid); return NULL; }
    for (Py_ssize_t k = 0; k < nc; k++) {
        PyObject *acc = count[k]
            ? Py_BuildValue("[dddd l]", sx[k], sy[k], sz[k], first[k], count[k])
            : Py_BuildValue("[dddO l]", sx[k], sy[k], sz[k], Py_None, 0L);
        if (!acc) { Py_DECREF(sums); Py_XDECREF(q_mid); return NULL; }
        PyList_SET_ITEM(sums, k, acc);
    }
    PyObject *r = PyTuple_Pack(2, sums, q_mid ? q_mid : Py_None);
    Py_DECREF(sums);
    Py_XDECREF(q_mid);
    return r;
fail:
    Py_DECREF(it);
    Py_XDECREF(q_mid);
    return NULL;
}

static PyMethodDef module_methods[] = {
    {"scan_window", (PyCFunction)(void (*)(void))scan_window, METH_FASTCALL,
     "scan_window(hist, t0, t, cands, oldest, mid) -> (sums, q_mid): see velocitymatch"},
    {NULL}
};

/* ------------------------------------------------------------------ set-up */

static int Kernel_init(Kernel *self, PyObject *args, PyObject *kwds) {
    static char *kw[] = {"settings", NULL};
    PyObject *st;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O", kw, &st)) return -1;
    struct { const char *name; double *dst; } f[] = {
        {"kp", &self->kp}, {"ki", &self->ki}, {"kp_heading", &self->kp_heading},
        {"ki_heading", &self->ki_heading}, {"init_seconds", &self->init_seconds},
        {"init_kp", &self->init_kp}, {"accel_rejection", &self->accel_rejection},
        {"turn_rate_rejection", &self->turn_rate_rejection}, {"bias_limit", &self->bias_limit},
        {"gps_heading_min_speed", &self->gps_heading_min_speed},
        {"mag_delay_min_turn", &self->mag_delay_min_turn}, {"mag_delay_tau", &self->mag_delay_tau},
        {"mag_delay_max", &self->mag_delay_max}, {"mag_max_pitch", &self->mag_max_pitch},
        {"mag_reject", &self->mag_reject}, {"mag_dip_reject", &self->mag_dip_reject},
        {"mag_norm_rate", &self->mag_norm_rate}, {"mag_gate", &self->mag_gate},
        {"mag_gate_gps_s", &self->mag_gate_gps_s}, {"mag_gate_timeout", &self->mag_gate_timeout},
        {"max_dt", &self->max_dt}, {"kp_gps", &self->kp_gps}, {"init_kp_gps", &self->init_kp_gps},
        {"gps_valid_s", &self->gps_valid_s}, {"bias_hold_weight", &self->bias_hold_weight},
        {"quality_tau", &self->quality_tau}, {"accel_lp_tau", &self->lp_tau},
        {"accel_norm_tau", &self->norm_tau}, {"accel_norm_sigma", &self->norm_sigma},
    };
    for (size_t i = 0; i < sizeof f / sizeof f[0]; i++)
        if (read_setting(st, f[i].name, f[i].dst) < 0) return -1;
    if (read_flag(st, "use_gps_course", &self->use_gps_course) < 0) return -1;
    if (read_flag(st, "use_centripetal", &self->use_centripetal) < 0) return -1;
    PyObject *md = PyObject_GetAttrString(st, "mag_delay");
    if (!md) return -1;
    self->mag_delay_given = md != Py_None;
    self->mag_delay = self->mag_delay_given ? PyFloat_AsDouble(md) : 0.0;
    Py_DECREF(md);
    if (PyErr_Occurred()) return -1;
    Py_INCREF(st);
    Py_XSETREF(self->settings, st);
    /* the state of a new filter (ComplementaryFilter.reset) */
    double q0[4] = {1.0, 0.0, 0.0, 0.0}, b0[3] = {0.0, 0.0, 0.0};
    if (set_q(self, q0) < 0 || set_bias(self, b0) < 0) return -1;
    self->have_t = self->have_t0 = self->have_gprev = self->have_mag = 0;
    self->gps_he_t = -1e9; self->gps_he_mean = 0.0;
    self->have_e_gps = 0; self->e_gps_t = -1e9; self->e_gps_w = 1.0;
    self->dt = 0.0;
    self->have_f = self->have_aprev = 0;
    self->mean = self->fast = G;
    self->a_var = self->g_var = 0.0;
    self->have_norm = 0;
    self->dip = self->deviation = self->gated_s = 0.0;
    self->lag_delay = self->lag_n = self->lag_r = self->lag_h = self->lag_hr = self->lag_rr = 0.0;
    self->ab_started = 0;
    self->applied[0] = self->applied[1] = self->applied[2] = 0.0;
    self->have_raw_prev = 0;
    self->repeats = 0;
    self->dphi[0] = self->dphi[1] = self->dphi[2] = 0.0;
    self->gyro_var = self->spin = 0.0;
    self->aligned = self->vm_started = 0;
    self->samples = self->long_gaps = self->accel_ignored_count = 0;
    self->mag_rejected_count = self->mag_gated_count = 0;
    return 0;
}

/* bind(diag, vm, on_unaligned, on_gap): the filter's diagnostics, its velocity matching,
 * and what to call for the rare paths */
static PyObject *Kernel_bind(Kernel *self, PyObject *args) {
    PyObject *diag, *vm, *on_unaligned, *on_gap;
    if (!PyArg_ParseTuple(args, "OOOO", &diag, &vm, &on_unaligned, &on_gap)) return NULL;
    PyObject *hist = PyObject_GetAttrString(vm, "hist");
    if (!hist) return NULL;
    PyObject *append = PyObject_GetAttrString(hist, "append");
    Py_DECREF(hist);
    if (!append) return NULL;
    Py_INCREF(diag); Py_INCREF(vm); Py_INCREF(on_unaligned); Py_INCREF(on_gap);
    Py_XSETREF(self->diag, diag);
    Py_XSETREF(self->vm, vm);
    self->aligned = self->vm_started = 0;  /* to be read from these */
    Py_XSETREF(self->hist_append, append);
    Py_XSETREF(self->on_unaligned, on_unaligned);
    Py_XSETREF(self->on_gap, on_gap);
    Py_RETURN_NONE;
}

/* ------------------------------------------------------------------ attributes */

static PyObject *get_q(Kernel *self, void *c) { Py_INCREF(self->q_list); return self->q_list; }
static int set_q_attr(Kernel *self, PyObject *v, void *c) {
    double q[4];
    if (!v || read4(v, q) < 0) return -1;
    return set_vector(self->q, &self->q_list, q, 4, v);
}
static PyObject *get_bias(Kernel *self, void *c) { Py_INCREF(self->bias_list); return self->bias_list; }
static int set_bias_attr(Kernel *self, PyObject *v, void *c) {
    double b[3];
    if (!v || read3(v, b, "bias") < 0) return -1;
    return set_vector(self->bias, &self->bias_list, b, 3, v);
}

/* an optional float: None when unset */
#define OPT_FLOAT(name, flag, field)                                                  \
    static PyObject *get_##name(Kernel *self, void *c) {                              \
        if (!self->flag) Py_RETURN_NONE;                                              \
        return PyFloat_FromDouble(self->field);                                       \
    }                                                                                 \
    static int set_##name(Kernel *self, PyObject *v, void *c) {                       \
        if (!v || v == Py_None) { self->flag = 0; return 0; }                         \
        double d = PyFloat_AsDouble(v);                                               \
        if (d == -1.0 && PyErr_Occurred()) return -1;                                 \
        self->flag = 1; self->field = d;                                              \
        return 0;                                                                     \
    }
OPT_FLOAT(t, have_t, t)
OPT_FLOAT(t0, have_t0, t0)

/* an optional 3-vector (a tuple), None when unset */
#define OPT_VEC(name, flag, field)                                                    \
    static PyObject *get_##name(Kernel *self, void *c) {                              \
        if (!self->flag) Py_RETURN_NONE;                                              \
        return tuple_of(self->field, 3);                                              \
    }                                                                                 \
    static int set_##name(Kernel *self, PyObject *v, void *c) {                       \
        if (!v || v == Py_None) { self->flag = 0; return 0; }                         \
        if (read3(v, self->field, #name) < 0) return -1;                              \
        self->flag = 1;                                                               \
        return 0;                                                                     \
    }
OPT_VEC(gyro_prev, have_gprev, gprev)
OPT_VEC(e_gps, have_e_gps, e_gps)

static PyObject *get_applied(Kernel *self, void *c) { return tuple_of(self->applied, 3); }
static int set_applied(Kernel *self, PyObject *v, void *c) {
    return (!v || read3(v, self->applied, "applied") < 0) ? -1 : 0;
}
static PyObject *get_dphi(Kernel *self, void *c) { return list_of(self->dphi, 3); }
static int set_dphi(Kernel *self, PyObject *v, void *c) {
    return (!v || read3(v, self->dphi, "dphi") < 0) ? -1 : 0;
}
/* AccelBias._raw_prev: only its reset to ((), ()) is ever set from Python */
static PyObject *get_raw_prev(Kernel *self, void *c) {
    if (!self->have_raw_prev) return Py_BuildValue("(()())");
    PyObject *g = tuple_of(self->raw_gyro, 3), *a = tuple_of(self->raw_accel, 3);
    PyObject *r = (g && a) ? PyTuple_Pack(2, g, a) : NULL;
    Py_XDECREF(g); Py_XDECREF(a);
    return r;
}
static int set_raw_prev(Kernel *self, PyObject *v, void *c) {
    if (!v) return -1;
    PyObject *g, *a;
    if (!PyArg_ParseTuple(v, "OO", &g, &a)) return -1;
    if (PyObject_Length(g) == 0) { PyErr_Clear(); self->have_raw_prev = 0; return 0; }
    if (read3(g, self->raw_gyro, "gyro") < 0 || read3(a, self->raw_accel, "accel") < 0) return -1;
    self->have_raw_prev = 1;
    return 0;
}

static PyGetSetDef Kernel_getset[] = {
    {"q", (getter)get_q, (setter)set_q_attr, "our attitude (list w, x, y, z; [NB] = R(q))", NULL},
    {"bias", (getter)get_bias, (setter)set_bias_attr, "gyro bias (list, rad/s, body)", NULL},
    {"t", (getter)get_t, (setter)set_t, "s, the last sample's time, or None", NULL},
    {"t0", (getter)get_t0, (setter)set_t0, "s, when the filter was aligned, or None", NULL},
    {"gyro_prev", (getter)get_gyro_prev, (setter)set_gyro_prev, "the last gyro sample, or None", NULL},
    {"e_gps", (getter)get_e_gps, (setter)set_e_gps, "nav-frame tilt error of the last velocity match, or None", NULL},
    {"applied", (getter)get_applied, (setter)set_applied, "m/s^2, the accelerometer bias subtracted", NULL},
    {"dphi", (getter)get_dphi, (setter)set_dphi, "rad, nav: the filter's own turning since the last fix", NULL},
    {"raw_prev", (getter)get_raw_prev, (setter)set_raw_prev, "the last IMU sample unlike the one before", NULL},
    {NULL}
};

static PyMemberDef Kernel_members[] = {
    {"have_mag", T_INT, offsetof(Kernel, have_mag), 0, "a magnetometer sample has been seen"},
    {"gps_he_t", T_DOUBLE, offsetof(Kernel, gps_he_t), 0, "s, of the last GPS heading error"},
    {"gps_he_mean", T_DOUBLE, offsetof(Kernel, gps_he_mean), 0, "rad, their running mean"},
    {"e_gps_t", T_DOUBLE, offsetof(Kernel, e_gps_t), 0, "s, of the last velocity match"},
    {"e_gps_w", T_DOUBLE, offsetof(Kernel, e_gps_w), 0, "its weight"},
    {"dt", T_DOUBLE, offsetof(Kernel, dt), 0, "s, the last IMU interval"},
    {"ab_started", T_INT, offsetof(Kernel, ab_started), 0, "the bias estimate runs"},
    {"repeats", T_LONG, offsetof(Kernel, repeats), 0, "IMU samples alike in a row"},
    {"gyro_var", T_DOUBLE, offsetof(Kernel, gyro_var), 0, "rad^2, gyro noise's share of phi"},
    {"spin", T_DOUBLE, offsetof(Kernel, spin), 0, "rad/s, the fastest body rate since the fix"},
    {NULL}
};

static PyMethodDef Kernel_methods[] = {
    {"update", (PyCFunction)(void (*)(void))Kernel_update, METH_FASTCALL,
     "update(t, gyro, accel, mag=None, vel_ned=None, acc_ned=None): one IMU sample"},
    {"bind", (PyCFunction)Kernel_bind, METH_VARARGS,
     "bind(diag, vm, on_unaligned, on_gap): the filter's parts the kernel works with"},
    {NULL}
};

static int Kernel_traverse(Kernel *self, visitproc visit, void *arg) {
    Py_VISIT(self->settings); Py_VISIT(self->q_list); Py_VISIT(self->bias_list);
    Py_VISIT(self->diag); Py_VISIT(self->vm); Py_VISIT(self->hist_append);
    Py_VISIT(self->on_unaligned); Py_VISIT(self->on_gap);
    return 0;
}

static int Kernel_clear(Kernel *self) {
    Py_CLEAR(self->settings); Py_CLEAR(self->q_list); Py_CLEAR(self->bias_list);
    Py_CLEAR(self->diag); Py_CLEAR(self->vm); Py_CLEAR(self->hist_append);
    Py_CLEAR(self->on_unaligned); Py_CLEAR(self->on_gap);
    return 0;
}

static void Kernel_dealloc(Kernel *self) {
    PyObject_GC_UnTrack(self);
    Kernel_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyTypeObject KernelType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "mavkin.kinematics._complementary.Kernel",
    .tp_doc = "The complementary filter's per-sample update, compiled (see complementary_compiled).",
    .tp_basicsize = sizeof(Kernel),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Kernel_init,
    .tp_dealloc = (destructor)Kernel_dealloc,
    .tp_traverse = (traverseproc)Kernel_traverse,
    .tp_clear = (inquiry)Kernel_clear,
    .tp_methods = Kernel_methods,
    .tp_members = Kernel_members,
    .tp_getset = Kernel_getset,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_complementary",
    "The complementary filter's per-sample update in C (see mavkin.kinematics.complementary_compiled).",
    -1, module_methods,
};

static int intern(PyObject **dst, const char *s) {
    *dst = PyUnicode_InternFromString(s);
    return *dst ? 0 : -1;
}

PyMODINIT_FUNC PyInit__complementary(void) {
    struct { PyObject **dst; const char *s; } names[] = {
        {&s_aligned, "aligned"}, {&s_prev, "_prev"}, {&s_declination, "declination"},
        {&s_samples, "samples"}, {&s_mag_deviation, "mag_deviation"}, {&s_mag_norm, "mag_norm"},
        {&s_mag_rejected, "mag_rejected"}, {&s_mag_rejected_count, "mag_rejected_count"},
        {&s_long_gaps, "long_gaps"}, {&s_initialising, "initialising"},
        {&s_centripetal_corrected, "centripetal_corrected"}, {&s_accel_noise, "accel_noise"},
        {&s_gyro_noise, "gyro_noise"}, {&s_accel_norm, "accel_norm"},
        {&s_accel_weight, "accel_weight"}, {&s_accel_ignored, "accel_ignored"},
        {&s_tilt_source, "tilt_source"}, {&s_error_angle, "error_angle"},
        {&s_accel_ignored_count, "accel_ignored_count"}, {&s_heading_source, "heading_source"},
        {&s_mag_delay, "mag_delay"}, {&s_mag_gated, "mag_gated"},
        {&s_mag_gated_count, "mag_gated_count"}, {&s_heading_error, "heading_error"},
        {&s_bias_held, "bias_held"}, {&s_bias, "bias"},
        {&v_gps_velocity, "gps velocity"}, {&v_accelerometer, "accelerometer"},
        {&v_none, "none"}, {&v_mag, "mag"}, {&v_gps, "gps"},
    };
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++)
        if (intern(names[i].dst, names[i].s) < 0) return NULL;
    PyObject *math = PyImport_ImportModule("math");
    if (!math) return NULL;
    math_hypot = PyObject_GetAttrString(math, "hypot");
    Py_DECREF(math);
    if (!math_hypot) return NULL;
    return kernel_module(&module, &KernelType, "Kernel");
}
