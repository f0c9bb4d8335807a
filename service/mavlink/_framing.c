/* The framer's fast path in C: one chunk that is exactly one good MAVLink frame.
 *
 * mavkin.mavlink.framing.Framer._whole_reference is the reference, decision for decision:
 * a tlog record or a UDP datagram is almost always one whole frame, and this is the
 * per-frame cost of ingestion. Anything else (junk, two frames, a bad CRC, an unknown
 * message id, a chunk cut short) returns None and the Python scan judges it, exactly as
 * when this module is not built.
 *
 * configure(crc_extra: dict, payload_len: dict, frame_type) sets the dialect's tables
 * and the Frame class; whole(data) -> (Frame, flags) | None, flags bit 0: the payload
 * was longer than the message (cut to size), bit 1: the frame is signed.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <string.h>

#define MAGIC_V1 0xFE
#define MAGIC_V2 0xFD
#define SIGNED 0x01
#define SIGNATURE_LEN 13
#define IDS 65536 /* message ids at or above are unknown here: the scan judges them */

static int16_t crc_extra[IDS];   /* -1: unknown */
static int16_t payload_len[IDS]; /* the message's full payload, bytes */
static PyObject *frame_type = NULL;
static int configured = 0;

/* CRC-16/MCRF4XX (MAVLink's X.25) of data, continued from crc */
static uint16_t x25(uint16_t crc, const uint8_t *data, Py_ssize_t n) {
    for (Py_ssize_t k = 0; k < n; k++) {
        uint8_t t = data[k] ^ (uint8_t)(crc & 0xFF);
        t ^= (uint8_t)(t << 4);
        crc = (uint16_t)((crc >> 8) ^ ((uint16_t)t << 8) ^ ((uint16_t)t << 3) ^ (t >> 4));
    }
    return crc;
}

static int fill(PyObject *table, int16_t *out, const char *what) {
    if (!PyDict_Check(table)) {
        PyErr_Format(PyExc_TypeError, "%s must be a dict of message id to int", what);
        return -1;
    }
    for (Py_ssize_t k = 0; k < IDS; k++) out[k] = -1;
    PyObject *key, *value;
    Py_ssize_t pos = 0;
    while (PyDict_Next(table, &pos, &key, &value)) {
        long id = PyLong_AsLong(key);
        if (id == -1 && PyErr_Occurred()) return -1;
        long v = PyLong_AsLong(value);
        if (v == -1 && PyErr_Occurred()) return -1;
        if (v < 0 || v > 255) {
            PyErr_Format(PyExc_ValueError, "%s[%ld] = %ld is not a byte", what, id, v);
            return -1;
        }
        if (id >= 0 && id < IDS) out[id] = (int16_t)v;
    }
    return 0;
}

static PyObject *configure(PyObject *mod, PyObject *args) {
    PyObject *extra, *lengths, *cls;
    if (!PyArg_ParseTuple(args, "OOO", &extra, &lengths, &cls)) return NULL;
    if (fill(extra, crc_extra, "crc_extra") < 0 || fill(lengths, payload_len, "payload_len") < 0) {
        configured = 0;
        return NULL;
    }
    Py_INCREF(cls);
    Py_XSETREF(frame_type, cls);
    configured = 1;
    Py_RETURN_NONE;
}

static PyObject *whole(PyObject *mod, PyObject *data) {
    if (!configured) {
        PyErr_SetString(PyExc_RuntimeError, "_framing.configure() was not called");
        return NULL;
    }
    Py_buffer view;
    if (PyObject_GetBuffer(data, &view, PyBUF_SIMPLE) < 0) return NULL;
    const uint8_t *b = (const uint8_t *)view.buf;
    Py_ssize_t n = view.len;
    PyObject *result = NULL;
    int hlen, flags = 0, version;
    long msgid;
    uint8_t plen;
    if (n < 8) goto general;
    plen = b[1];
    if (b[0] == MAGIC_V1) {
        if (n != 8 + plen) goto general;
        hlen = 6;
        msgid = b[5];
        version = 1;
    } else if (b[0] == MAGIC_V2) {
        uint8_t f = b[2];
        if ((f & ~SIGNED) || n != 12 + plen + ((f & SIGNED) ? SIGNATURE_LEN : 0)) goto general;
        hlen = 10;
        msgid = b[7] | (b[8] << 8) | ((long)b[9] << 16);
        version = 2;
        if (f & SIGNED) flags |= 2;
    } else {
        goto general;
    }
    if (msgid >= IDS || crc_extra[msgid] < 0) goto general;
    int end = hlen + plen;
    uint8_t ex = (uint8_t)crc_extra[msgid];
    uint16_t crc = x25(x25(0xFFFF, b + 1, end - 1), &ex, 1);
    if ((b[end] | (b[end + 1] << 8)) != crc) goto general;

    int size = payload_len[msgid];
    PyObject *payload;
    if (plen == size) {
        payload = PyBytes_FromStringAndSize((const char *)b + hlen, plen);
    } else if (plen < size) { /* MAVLink 2 cuts trailing zeros: they come back */
        payload = PyBytes_FromStringAndSize(NULL, size);
        if (payload) {
            char *p = PyBytes_AS_STRING(payload);
            memcpy(p, b + hlen, plen);
            memset(p + plen, 0, size - plen);
        }
    } else { /* a newer dialect's extension fields (or a lie): what we know */
        payload = PyBytes_FromStringAndSize((const char *)b + hlen, size);
        flags |= 1;
    }
    if (!payload) goto done;
    PyObject *raw;
    if (PyBytes_CheckExact(data)) {
        Py_INCREF(data);
        raw = data;
    } else {
        raw = PyBytes_FromStringAndSize((const char *)b, n);
        if (!raw) { Py_DECREF(payload); goto done; }
    }
    int sysid, compid, seq;
    if (version == 1) {
        sysid = b[3]; compid = b[4]; seq = b[2];
    } else {
        sysid = b[5]; compid = b[6]; seq = b[4];
    }
    PyObject *frame = PyObject_CallFunction(frame_type, "liiiiNN", msgid, sysid, compid, seq,
                                            version, payload, raw);
    if (!frame) goto done;
    result = Py_BuildValue("(Ni)", frame, flags);
    goto done;
general:
    Py_INCREF(Py_None);
    result = Py_None;
done:
    PyBuffer_Release(&view);
    return result;
}

/* scan(buf, i, n, final, pend_end) -> (code, at, a, b): from i, the next thing the scan
 * of Framer.feed must decide, passing over in C what it would pass over byte by byte.
 * pend_end: -1 no failed candidate pending; -2 one pending that no position judges (a
 * truncated one); >= 0 the end of the pending one, judged at the first candidate at or
 * past it. Codes: 0 no magic byte from i (at = n); 1 judge the pending candidate (at =
 * where the scan stands); 2 a good frame at `at` of `a` bytes; 3 the candidate at `at`
 * needs more bytes; 4 a failed candidate at `at` while none is pending: `a` its span's
 * end, b = kind (0 header, 1 crc, 2 unknown id, 3 truncated) << 24 | msgid & 0xFFFFFF.
 * Framer._scan_reference is the reference, decision for decision. */
static PyObject *scan(PyObject *mod, PyObject *args) {
    Py_buffer view;
    Py_ssize_t i, n, pend_end;
    int final;
    if (!configured) {
        PyErr_SetString(PyExc_RuntimeError, "_framing.configure() was not called");
        return NULL;
    }
    if (!PyArg_ParseTuple(args, "y*nnpn", &view, &i, &n, &final, &pend_end)) return NULL;
    const uint8_t *b = (const uint8_t *)view.buf;
    if (n > view.len) n = view.len;
    int code = 0;
    Py_ssize_t at = n, a = 0, kind_id = 0;
    int pending = pend_end != -1;
    Py_ssize_t failed_at = -2, failed_total = 0; /* the last candidate whose CRC failed */
    for (; i <= n; i++) {
        while (i < n && b[i] != MAGIC_V1 && b[i] != MAGIC_V2) i++;
        if (pend_end >= 0 && i >= pend_end) { code = 1; at = i; break; }
        if (i >= n) { code = 0; at = n; break; }
        if (n - i < 3) { code = 3; at = i; break; }
        uint8_t plen = b[i + 1];
        Py_ssize_t hlen, total;
        if (b[i] == MAGIC_V1) {
            hlen = 6;
            total = 8 + plen;
        } else {
            uint8_t f = b[i + 2];
            if (f & ~SIGNED) {
                if (!pending) {
                    code = 4; at = i;
                    a = i + 12 + plen + ((f & SIGNED) ? SIGNATURE_LEN : 0);
                    kind_id = (0L << 24) | 0xFFFFFF;
                    break;
                }
                continue;
            }
            hlen = 10;
            total = 12 + plen + ((f & SIGNED) ? SIGNATURE_LEN : 0);
        }
        if (n - i < total) {
            if (!final) { code = 3; at = i; break; }
            if (!pending) { code = 4; at = i; a = n; kind_id = (3L << 24) | 0xFFFFFF; break; }
            continue;
        }
        long msgid = b[i] == MAGIC_V1 ? b[i + 5]
                                      : (b[i + 7] | (b[i + 8] << 8) | ((long)b[i + 9] << 16));
        int known = msgid < IDS && crc_extra[msgid] >= 0;
        Py_ssize_t end = i + hlen + plen;
        int good = 0;
        if (known) {
            /* a candidate whose bytes are the one before's, shifted by one (a run of one
             * byte value: a flood of magic bytes), has that one's checksum: it failed */
            if (failed_at == i - 1 && failed_total == total &&
                memcmp(b + i - 1, b + i, (size_t)total) == 0) {
                failed_at = i;
            } else {
                uint8_t ex = (uint8_t)crc_extra[msgid];
                uint16_t crc = x25(x25(0xFFFF, b + i + 1, end - i - 1), &ex, 1);
                good = (b[end] | (b[end + 1] << 8)) == crc;
                if (!good) { failed_at = i; failed_total = total; }
            }
        }
        if (good) { code = 2; at = i; a = total; break; }
        if (!pending) {
            code = 4; at = i; a = i + total;
            kind_id = ((Py_ssize_t)(known ? 1 : 2) << 24) | (msgid & 0xFFFFFF);
            break;
        }
    }
    PyBuffer_Release(&view);
    return Py_BuildValue("(innn)", code, at, a, kind_id);
}

static PyMethodDef methods[] = {
    {"scan", scan, METH_VARARGS,
     "scan(buf, i, n, final, pend_end) -> (code, at, a, b): the next decision of the "
     "framer's scan from i (see the comment above it in _framing.c)."},
    {"configure", configure, METH_VARARGS,
     "configure(crc_extra, payload_len, frame_type): the dialect's tables (message id to "
     "CRC_EXTRA and to full payload length) and the class whole() makes."},
    {"whole", whole, METH_O,
     "whole(data) -> (frame, flags) or None: data as exactly one good frame; flags bit 0 "
     "the payload was cut to size, bit 1 the frame is signed. None: the scan judges it."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_framing",
    "The framer's one-whole-frame path in C (see mavkin.mavlink.framing).", -1, methods,
};

PyMODINIT_FUNC PyInit__framing(void) { return PyModule_Create(&module); }
