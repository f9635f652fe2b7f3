/* flowears.blocks._native: the block library's C kernels (blocks/loc/_refine.c, blocks/sep/_average.c,
 * blocks/sep/_gss.c, blocks/sep/_postfilter.c), one shared library that setuptools builds as an extension
 * module.  Python reaches the kernels through ctypes (blocks/native.py); this module itself exports nothing.
 */
#include <Python.h>

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_native", "the block library's C kernels (ctypes)", -1,
                                    NULL};

PyMODINIT_FUNC PyInit__native(void) { return PyModule_Create(&module); }
