/* cosim._planfast: cosim.trajectory.smooth.plan's common case in one call from Python.
 *
 * plan(distance, limits, period, settling_time, duration, suppress, sine_at) plans with
 * traj_plan_member (fmus/trajectory/windows.c, where the maths is) and returns the
 * SmoothProfile (cosim/trajectory/family.py) with the fields SmoothProfile._planned gives, or
 * None for anything it does not take as it is: suppression, argument types other than
 * float / int / None (bool, text, numpy scalars), limits other than a plain Limits, an
 * explicit 0 for an option, and every error (the Python path then gives the message). Why
 * not cffi: through cffi the call's twelve arguments, the unpacking of its results and the
 * object built in Python cost about three times the planning itself (benchmarks/
 * plan_speed.py). The digest of the C sources it was built from is digest(); the Python side
 * uses it only when that equals the cffi core's (cosim/trajectory/smooth.py).
 */
#define PY_SSIZE_T_CLEAN
#ifndef Py_LIMITED_API
#define Py_LIMITED_API 0x030B0000 /* the stable ABI of CPython 3.11, as the cffi modules */
#endif
#include <Python.h>

#include "trajectory/trajectory.h"

#include <math.h>

#ifndef COSIM_PLANFAST_DIGEST
#define COSIM_PLANFAST_DIGEST "unknown"
#endif

static PyObject *limits_type, *profile_type, *empty_tuple;
static newfunc object_new; /* object.__new__ */
static PyObject *s_limits[6], *s_distance, *s_period, *s_gain, *s_widths, *s_duration,
    *s_direction, *s_p;
static const char *const limit_names[6] = {"velocity", "acceleration", "jerk", "snap",
                                           "crackle", "pop"};

/* a plain float or int as a double into *out: 1; None: 0 with *out = 0; anything else (or an
 * int out of range): -1, no Python error left */
static int real_or_none(PyObject *x, double *out)
{
    if (x == Py_None) {
        *out = 0.0;
        return 0;
    }
    if (PyFloat_CheckExact(x)) {
        *out = PyFloat_AsDouble(x);
    } else if (PyLong_CheckExact(x)) {
        *out = PyLong_AsDouble(x);
        if (*out == -1.0 && PyErr_Occurred()) {
            PyErr_Clear();
            return -1;
        }
    } else {
        return -1;
    }
    return *out == 0.0 ? -1 : 1; /* an explicit 0 is refused by the Python path */
}

static int set(PyObject *obj, PyObject *name, PyObject *value)
{
    int rc;
    if (value == NULL) {
        return -1;
    }
    rc = PyObject_SetAttr(obj, name, value);
    Py_DECREF(value);
    return rc;
}

static PyObject *plan(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    double distance, bounds[6], period, settling, target;
    PyObject *limits, *sine_at, *obj, *widths;
    traj_member m;
    int boxes, k;
    (void)self;
    if (nargs != 7) {
        PyErr_SetString(PyExc_TypeError, "plan takes 7 arguments");
        return NULL;
    }
    if (limits_type == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "cosim._planfast: setup() was not called");
        return NULL;
    }
    limits = args[1], sine_at = args[6];
    if (!PyTuple_CheckExact(args[5]) || PyTuple_Size(args[5]) != 0 ||
        real_or_none(args[0], &distance) != 1 || real_or_none(args[2], &period) < 0 ||
        real_or_none(args[3], &settling) < 0 || real_or_none(args[4], &target) < 0 ||
        !PyUnicode_CheckExact(sine_at)) {
        Py_RETURN_NONE;
    }
    if (PyUnicode_CompareWithASCIIString(sine_at, "pop") == 0) {
        boxes = 4;
    } else if (PyUnicode_CompareWithASCIIString(sine_at, "crackle") == 0) {
        boxes = 3;
    } else if (PyUnicode_CompareWithASCIIString(sine_at, "snap") == 0) {
        boxes = 2;
    } else {
        Py_RETURN_NONE;
    }
    if (limits == Py_None) {
        for (k = 0; k < 6; k++) {
            bounds[k] = INFINITY;
        }
    } else if ((PyObject *)Py_TYPE(limits) == limits_type) {
        for (k = 0; k < 6; k++) { /* Limits' fields are floats (its __post_init__) */
            PyObject *v = PyObject_GetAttr(limits, s_limits[k]);
            if (v == NULL) {
                return NULL;
            }
            bounds[k] = PyFloat_AsDouble(v);
            Py_DECREF(v);
            if (bounds[k] == -1.0 && PyErr_Occurred()) {
                return NULL;
            }
        }
    } else {
        Py_RETURN_NONE;
    }
    if (traj_plan_member(&m, distance, bounds, boxes, period, settling, target, NULL, 0)) {
        Py_RETURN_NONE;
    }
    /* object.__new__(SmoothProfile), then the fields of SmoothProfile._planned */
    obj = object_new((PyTypeObject *)profile_type, empty_tuple, NULL);
    if (obj == NULL) {
        return NULL;
    }
    widths = PyTuple_New(boxes);
    if (widths == NULL) {
        Py_DECREF(obj);
        return NULL;
    }
    for (k = 0; k < boxes; k++) {
        PyObject *w = PyFloat_FromDouble(m.widths[k]);
        if (w == NULL) {
            Py_DECREF(widths);
            Py_DECREF(obj);
            return NULL;
        }
        if (PyTuple_SetItem(widths, k, w)) { /* steals w */
            Py_DECREF(widths);
            Py_DECREF(obj);
            return NULL;
        }
    }
    if (set(obj, s_distance, PyFloat_FromDouble(distance)) ||
        set(obj, s_period, PyFloat_FromDouble(m.period)) ||
        set(obj, s_gain, PyFloat_FromDouble(m.gain)) || set(obj, s_widths, widths) ||
        set(obj, s_duration, PyFloat_FromDouble(m.duration)) ||
        set(obj, s_direction, PyFloat_FromDouble(distance >= 0.0 ? 1.0 : -1.0))) {
        Py_DECREF(obj);
        return NULL;
    }
    if (PyObject_SetAttr(obj, s_p, Py_None)) {
        Py_DECREF(obj);
        return NULL;
    }
    return obj;
}

/* setup(Limits, SmoothProfile): the two classes plan() checks for and builds */
static PyObject *setup(PyObject *self, PyObject *args)
{
    PyObject *lim, *prof;
    (void)self;
    if (!PyArg_ParseTuple(args, "O!O!", &PyType_Type, &lim, &PyType_Type, &prof)) {
        return NULL;
    }
    Py_INCREF(lim);
    Py_INCREF(prof);
    Py_XDECREF(limits_type);
    Py_XDECREF(profile_type);
    limits_type = lim, profile_type = prof;
    Py_RETURN_NONE;
}

static PyObject *digest(PyObject *self, PyObject *args)
{
    (void)self, (void)args;
    return PyUnicode_FromString(COSIM_PLANFAST_DIGEST);
}

static PyMethodDef methods[] = {
    {"plan", (PyCFunction)(void (*)(void))plan, METH_FASTCALL,
     "plan(distance, limits, period, settling_time, duration, suppress, sine_at): the "
     "SmoothProfile, or None (the Python path then plans)"},
    {"setup", setup, METH_VARARGS, "setup(Limits, SmoothProfile)"},
    {"digest", digest, METH_NOARGS, "SHA-256 of the C sources this module was built from"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "cosim._planfast",
    "cosim.trajectory.smooth.plan's common case in one C call (cosim/csrc/planfast.c)", -1,
    methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__planfast(void)
{
    int k;
    for (k = 0; k < 6; k++) {
        s_limits[k] = PyUnicode_InternFromString(limit_names[k]);
        if (s_limits[k] == NULL) {
            return NULL;
        }
    }
    s_distance = PyUnicode_InternFromString("distance");
    s_period = PyUnicode_InternFromString("period");
    s_gain = PyUnicode_InternFromString("gain");
    s_widths = PyUnicode_InternFromString("widths");
    s_duration = PyUnicode_InternFromString("duration");
    s_direction = PyUnicode_InternFromString("direction");
    s_p = PyUnicode_InternFromString("_p");
    empty_tuple = PyTuple_New(0);
    object_new = (newfunc)PyType_GetSlot(&PyBaseObject_Type, Py_tp_new);
    if (object_new == NULL || !s_distance || !s_period || !s_gain || !s_widths || !s_duration || !s_direction ||
        !s_p || !empty_tuple) {
        return NULL;
    }
    return PyModule_Create(&module);
}
