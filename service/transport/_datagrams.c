/* mavkin.transport._datagrams: a burst of UDP datagrams in one system call.
 *
 * recv_many(fd, buf, slot) takes what is already queued on a non-blocking read of an
 * IPv4 UDP socket, up to len(buf) // slot datagrams, with one recvmmsg(2) and one
 * release of the interpreter lock: reading them one recvfrom at a time releases and
 * takes the lock once a datagram, and under load every take waits for the event loop's
 * thread to give it up (tests/test_transport_compiled.py holds it to recvfrom's
 * answers). Linux only; elsewhere the module has no recv_many and the transport reads a
 * datagram at a time.
 */
#define _GNU_SOURCE
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#ifdef __linux__
#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <string.h>
#include <sys/socket.h>

#define MAX_BURST 256

/* (host, port) as socket.recvfrom gives it for AF_INET */
static PyObject *address(const struct sockaddr_in *a) {
    char host[INET_ADDRSTRLEN];
    if (!inet_ntop(AF_INET, &a->sin_addr, host, sizeof host)) return PyErr_SetFromErrno(PyExc_OSError);
    return Py_BuildValue("(si)", host, (int)ntohs(a->sin_port));
}

/* [(bytes, (host, port)), ...], oldest first; [] when nothing is queued. A datagram
 * longer than ``slot`` is an error: the caller gives slots of the largest datagram. */
static PyObject *recv_many(PyObject *self, PyObject *args) {
    int fd;
    Py_buffer buf;
    Py_ssize_t slot;
    if (!PyArg_ParseTuple(args, "iw*n:recv_many", &fd, &buf, &slot)) return NULL;
    PyObject *out = NULL;
    Py_ssize_t n = slot > 0 ? buf.len / slot : 0;
    if (n > MAX_BURST) n = MAX_BURST;
    if (slot <= 0 || slot > 65536 || n < 1) {
        PyErr_Format(PyExc_ValueError,
                     "recv_many needs 0 < slot <= 65536 and a buffer of at least one slot, "
                     "got slot %zd and %zd bytes", slot, buf.len);
        goto done;
    }
    struct mmsghdr msgs[MAX_BURST];
    struct iovec iov[MAX_BURST];
    struct sockaddr_in addrs[MAX_BURST];
    memset(msgs, 0, sizeof(struct mmsghdr) * (size_t)n);
    for (Py_ssize_t i = 0; i < n; i++) {
        iov[i].iov_base = (char *)buf.buf + i * slot;
        iov[i].iov_len = (size_t)slot;
        msgs[i].msg_hdr.msg_iov = &iov[i];
        msgs[i].msg_hdr.msg_iovlen = 1;
        msgs[i].msg_hdr.msg_name = &addrs[i];
        msgs[i].msg_hdr.msg_namelen = sizeof(struct sockaddr_in);
    }
    int got, err = 0;
    Py_BEGIN_ALLOW_THREADS
    got = recvmmsg(fd, msgs, (unsigned int)n, MSG_DONTWAIT, NULL);
    if (got < 0) err = errno;
    Py_END_ALLOW_THREADS
    if (got < 0) {
        if (err == EAGAIN || err == EWOULDBLOCK || err == EINTR) {
            out = PyList_New(0);
        } else {
            errno = err;
            PyErr_SetFromErrno(PyExc_OSError);
        }
        goto done;
    }
    out = PyList_New(got);
    if (!out) goto done;
    PyObject *last = NULL; /* a burst is mostly from one peer: one address tuple for them */
    const struct sockaddr_in *last_a = NULL;
    for (int i = 0; i < got; i++) {
        if (msgs[i].msg_hdr.msg_flags & MSG_TRUNC) {
            PyErr_Format(PyExc_OSError, "a datagram longer than the %zd-byte slot", slot);
            Py_CLEAR(out);
            break;
        }
        const struct sockaddr_in *a = &addrs[i];
        if (msgs[i].msg_hdr.msg_namelen < sizeof(struct sockaddr_in) || a->sin_family != AF_INET) {
            PyErr_SetString(PyExc_OSError, "recv_many reads IPv4 sockets only");
            Py_CLEAR(out);
            break;
        }
        if (!last || a->sin_port != last_a->sin_port || a->sin_addr.s_addr != last_a->sin_addr.s_addr) {
            Py_XDECREF(last);
            last = address(a);
            last_a = a;
            if (!last) {
                Py_CLEAR(out);
                break;
            }
        }
        PyObject *data = PyBytes_FromStringAndSize(iov[i].iov_base, (Py_ssize_t)msgs[i].msg_len);
        if (!data) {
            Py_CLEAR(out);
            break;
        }
        PyObject *pair = PyTuple_Pack(2, data, last);
        Py_DECREF(data);
        if (!pair) {
            Py_CLEAR(out);
            break;
        }
        PyList_SET_ITEM(out, i, pair);
    }
    Py_XDECREF(last);
done:
    PyBuffer_Release(&buf);
    return out;
}

static PyMethodDef methods[] = {
    {"recv_many", recv_many, METH_VARARGS,
     "recv_many(fd, buf, slot) -> [(bytes, (host, port)), ...]: the UDP datagrams queued "
     "on an IPv4 socket, at most len(buf) // slot (and 256), in one recvmmsg without "
     "waiting; [] when none is queued."},
    {NULL, NULL, 0, NULL},
};
#else
static PyMethodDef methods[] = {{NULL, NULL, 0, NULL}};
#endif

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "mavkin.transport._datagrams",
    "A burst of UDP datagrams in one system call (Linux).", -1, methods,
};

PyMODINIT_FUNC PyInit__datagrams(void) { return PyModule_Create(&module); }
