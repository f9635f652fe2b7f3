/* flowears.blocks._native: the block library's C kernels (blocks/loc/_refine.c, blocks/loc/_front.c,
 * blocks/sep/_average.c, blocks/sep/_gss.c, blocks/sep/_postfilter.c, blocks/track/_kalman.c, blocks/dsp/_ola.c,
 * blocks/noise/_noise.c), one shared library
 * that setuptools builds as an extension module.  Python reaches the kernels through ctypes (blocks/native.py);
 * this module itself exports one function, address(), the data pointer of a C-contiguous buffer (a numpy array)
 * for those calls: a twentieth of the time of numpy's ``a.ctypes.data``, which builds a helper object each time.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

static PyObject *address(PyObject *self, PyObject *obj)
{
    Py_buffer view;
    (void)self;
    if (PyObject_GetBuffer(obj, &view, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    PyObject *out = PyLong_FromVoidPtr(view.buf);
    PyBuffer_Release(&view);
    return out;
}

static PyMethodDef methods[] = {
    {"address", address, METH_O,
     "address(array) -> int: the data pointer of a C-contiguous buffer (BufferError if it is not one)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_native", "the block library's C kernels (ctypes)", -1,
                                    methods};

PyMODINIT_FUNC PyInit__native(void) { return PyModule_Create(&module); }
